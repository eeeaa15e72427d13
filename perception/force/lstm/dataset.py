"""The on-disk poke data: one compressed shard per set of four touches and a manifest, in the force data's layout.

Format `gripcell-poke`, version 1 (see docs/force_data.md, "Poke sets"):

    DIR/manifest.json        format, version, image size, frame rate, and one entry per finished set: its shard
                             file, frame count, SHA-256 and metadata (material, variation, set index, seed)
    DIR/episodes/<id>.npz    rgb (N, H, W, 3) uint8 fixed-camera images; force_n (N,) float32 the load cell (truth);
                             stage_m (N,) float32 the stage's travel along the rod; stamp_s (N,) float32;
                             touch (N,) int8 the touch under way (0 to 3, -1 at rest); loading (N,) bool pressing in

Written and resumed as the force data are (`perception.force.dataset`): a shard under a temporary name renamed into
place, then the manifest, so an interrupted collection leaves only finished sets.
"""

from __future__ import annotations

from pathlib import Path

from perception.force.dataset import ForceDataset

POKE_ARRAYS = ("rgb", "force_n", "stage_m", "stamp_s", "touch", "loading")


class PokeDataset(ForceDataset):
    """The poke station's sets on disk (an episode here is one set of four touches)."""

    FORMAT = "gripcell-poke"
    ARRAYS = POKE_ARRAYS
    COLLECT = "gripcell collect lstm"

    def __init__(self, root: Path, create: bool = False, image_shape: tuple[int, int, int] = (128, 128, 3),
                 frame_hz: float = 60.0) -> None:
        super().__init__(root, create, image_shape, frame_hz)


GRASP_ARRAYS = ("rgb", "force_n", "wrist_force_n", "stamp_s", "command")


class GraspSequenceDataset(ForceDataset):
    """Wrist-camera sequences of grasps run by the one loop (an episode here is one grasp run): the frames an `lstm`
    force source is trained on for one gripper.

    Format `gripcell-grasp-seq`, version 1 (docs/force_data.md, "Grasp sequences"): each shard holds rgb (N, H, W, 3)
    uint8 the wrist frames as the loop received them; force_n (N,) float32 the load cell's force when each frame was
    taken (truth, a label); wrist_force_n (N,) float32 the wrist force-torque sensor's reading then (a rigid head's;
    0 for the origami: the bed's label); stamp_s (N,) float32 each frame's time; command (N,) float32 the grip command in force
    then (the actuator's unit; the bed: its vacuum, 0 while it is fluid)."""

    FORMAT = "gripcell-grasp-seq"
    ARRAYS = GRASP_ARRAYS
    COLLECT = "gripcell collect lstm --grasp GRIPPER"
