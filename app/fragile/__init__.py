"""The fragile suite: `bench fragile` compares the force sources on objects that break."""
