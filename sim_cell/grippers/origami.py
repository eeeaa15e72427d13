"""The dual-origami fluidic soft gripper as a pseudo-rigid-body chain (seed 000, sec. II-A/B).

Each finger is a chain of pouch modules joined at revolute joints. Pressure P drives
joint n towards a free rest angle phi_n(P): the folded zig-zag first unfolds (the finger
deploys, i.e. lengthens), then the whole chain bends inwards (quasi-sequential). The
joint is a nonlinear torsional spring k(P, theta) with viscous damping c:

    tau_n = k(P, theta_n) * (phi_n(P) - theta_n) - c * omega_n
    k(P, theta) = k0 * (1 + kp * P / P_max) * (1 + k_theta * (theta - phi)^2)

Grip force is not computed here: it comes out of PyBullet's contact solver.

Explicit torques at dt = 1/240 are unstable for such a light chain, so every link's
inertia is padded until the chain's fastest mode meets h^2 k/m + 2 h c/m < 4 (see
`padded_inertia`). The pad slows the finger's own vibration modes (about 13 Hz) but
keeps the quasi-static grip within 0.5 % of a dt = 1/2400 reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim_cell.grippers.base import Gripper
from sim_cell.interface import FingerChain, GripperSpec, JointSpring, Pose

# One colour per keypoint (joint markers, then the tip), distinct in hue for the camera.
_MARKER_PALETTE = np.array(
    [
        [1.00, 0.10, 0.10],
        [1.00, 0.85, 0.00],
        [0.10, 0.45, 1.00],
        [1.00, 0.00, 1.00],
        [0.00, 1.00, 1.00],
        [1.00, 0.50, 0.00],
        [0.55, 0.00, 1.00],
        [0.00, 0.80, 0.25],
    ]
)


@dataclass(frozen=True)
class OrigamiDesign:
    """Geometry and PRBM parameters of one dual-origami gripper design."""

    name: str  # registry name, e.g. "origami3"
    joints: int  # pouch joints per finger
    link_length_m: float  # length of one pouch module (m)
    link_mass_kg: float = 0.012  # mass of one pouch module (kg)
    link_thickness_m: float = 0.012  # along the squeeze axis (m)
    link_width_m: float = 0.024  # across the squeeze axis (m)
    finger_spacing_m: float = 0.05  # finger base distance from the palm centre (m)
    pressure_max_pa: float = 80e3  # regulator and pouch limit (Pa)
    deploy_end_frac: float = 0.35  # P / P_max at which the zig-zag is fully unfolded
    bend_start_frac: float = 0.25  # P / P_max at which bending starts (overlap: quasi-sequential)
    fold_angle_rad: float = 0.45  # zig-zag fold of each joint at P = 0 (rad)
    bend_max_rad: float = 0.5  # bend of each joint at P_max (rad)
    k0_nm_per_rad: float = 0.25  # joint stiffness at P = 0 and no deflection (N m / rad)
    kp: float = 3.0  # relative stiffening at P_max
    k_theta: float = 2.0  # hardening with deflection (1 / rad^2)
    damping_nms: float = 0.015  # joint viscous damping c (N m s / rad)
    max_deflection_rad: float = 1.2  # deflection at which the spring law saturates (rad)
    physics_dt_s: float = 1.0 / 240.0  # step the pad is sized for (s)
    pad_safety: float = 1.5  # margin on the stability bound
    tcp_depth_m: float = 0.065  # TCP below the palm's lower face (m)
    palm_offset_m: float = 0.045  # palm above the flange frame (m)

    @property
    def fold_pattern(self) -> np.ndarray:
        """Zig-zag sign of each joint's fold: outward first, tip link ends vertical."""
        if self.joints == 2:
            return np.array([-1.0, 1.0])
        pattern = np.zeros(self.joints)
        pattern[0::2] = -1.0
        pattern[1::2] = 2.0
        pattern[-1] = -(pattern[:-1].sum())
        return pattern


def _smoothstep(x: np.ndarray | float) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def padded_inertia(design: OrigamiDesign) -> float:
    """Isotropic link inertia (kg m^2) that keeps the explicit spring-damper chain stable.

    A chain of equal links and springs has its fastest mode at about 4 k / I, so the
    bound h^2 k/m + 2 h c/m < 4 becomes h^2 (4 k_max) / I + 2 h (2 c) / I < 4.
    """
    h = design.physics_dt_s
    k_max = (
        design.k0_nm_per_rad
        * (1.0 + design.kp)
        * (1.0 + design.k_theta * design.max_deflection_rad**2)
    )
    needed = (h * h * 4.0 * k_max + 2.0 * h * 2.0 * design.damping_nms) / 4.0
    return design.pad_safety * needed


class OrigamiGripper(Gripper):
    """Two opposed origami fingers on a palm, torque-driven by the PRBM law."""

    def __init__(self, design: OrigamiDesign) -> None:
        self.design = design
        self._fold = design.fold_pattern
        self._colors = _MARKER_PALETTE[: 2 * (design.joints + 1)].reshape(2, design.joints + 1, 3)

    @cached_property
    def spec(self) -> GripperSpec:
        d = self.design
        return GripperSpec(
            name=d.name,
            pressure_max_pa=d.pressure_max_pa,
            fingers=2,
            joints_per_finger=d.joints,
            opening_m=2.0 * (d.finger_spacing_m - d.link_thickness_m / 2.0),
            rest_pa=tuple(float(p) for p in np.linspace(0.0, d.pressure_max_pa, 33)),
            rest_rad=tuple(tuple(float(a) for a in self.rest_angles(p).ravel())
                           for p in np.linspace(0.0, d.pressure_max_pa, 33)),
            marker_rgb=tuple(tuple(float(c) for c in rgb) for rgb in self._colors.reshape(-1, 3)),
            chain=self._chain(),
            spring=self.spring,
            force_source="origripnet",  # its own sensor for the grip force: the wrist camera
        )

    @cached_property
    def spring(self) -> JointSpring:
        """The joints' spring law: what the cell drives them with, and what a controller may know of them."""
        d = self.design
        return JointSpring(d.k0_nm_per_rad, d.kp, d.k_theta, d.max_deflection_rad, d.pressure_max_pa, d.damping_nms)

    def _chain(self) -> FingerChain:
        """The finger kinematics exactly as `urdf` builds them, as design data (tests check them against the cell)."""
        d = self.design
        sides = (-1.0, 1.0)  # finger 0 on the palm's -x side
        return FingerChain(
            base=tuple(Pose((side * d.finger_spacing_m, 0.0, 0.02)) for side in sides),  # under the palm's face
            axes=tuple(((0.0, -side, 0.0),) * d.joints for side in sides),  # a positive angle bends inwards
            link_lengths_m=((d.link_length_m,) * d.joints,) * len(sides),
            markers=tuple(tuple(finger) for finger in self.marker_points()),
            tcp_m=(0.0, 0.0, 0.02 + d.tcp_depth_m),
        )

    def finger_joint_names(self) -> list[list[str]]:
        return [[f"finger{f}_joint{n}" for n in range(self.design.joints)] for f in range(2)]

    def marker_colors(self) -> np.ndarray:
        return self._colors.copy()

    def marker_points(self) -> list[list[tuple[int, tuple[float, float, float]]]]:
        d = self.design
        side = -d.link_width_m / 2  # on the face the wrist camera sees
        per_finger = [(n, (0.0, side, 0.0)) for n in range(d.joints)] + [(d.joints - 1, (0.0, side, d.link_length_m))]
        return [list(per_finger) for _ in range(2)]

    def rest_angles(self, pressure_pa: float) -> np.ndarray:
        d = self.design
        frac = float(np.clip(pressure_pa / d.pressure_max_pa, 0.0, 1.0))
        deploy = _smoothstep(frac / d.deploy_end_frac)
        bend = _smoothstep((frac - d.bend_start_frac) / (1.0 - d.bend_start_frac))
        phi = self._fold * d.fold_angle_rad * (1.0 - deploy) + d.bend_max_rad * bend
        return np.tile(phi, (2, 1))

    def joint_torques(self, pressure_pa: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return self.spring.torque(pressure_pa, self.rest_angles(pressure_pa) - q) - self.spring.damping_nms * qd

    def urdf(self, parent_link: str) -> str:
        d = self.design
        parts = [
            f'<link name="{self.palm_link}">{_inertial(0.15, 2e-4)}'
            f"{_box_visual((0.13, 0.05, 0.02), (0, 0, 0.01), (0.85, 0.85, 0.88, 1))}"
            f"{_box_collision((0.13, 0.05, 0.02), (0, 0, 0.01))}</link>",
            _fixed_joint("palm_mount", parent_link, self.palm_link, (0, 0, d.palm_offset_m)),
            f'<link name="{self.tcp_link}">{_inertial(0.001, 1e-7)}</link>',
            _fixed_joint("tcp_joint", self.palm_link, self.tcp_link, (0, 0, 0.02 + d.tcp_depth_m)),
        ]
        for f, side in enumerate((-1.0, 1.0)):
            parts.extend(self._finger_urdf(f, side))
        return "\n".join(parts)

    def _finger_urdf(self, f: int, side: float) -> list[str]:
        d = self.design
        inertia = padded_inertia(d)
        size = (d.link_thickness_m, d.link_width_m, d.link_length_m)
        # Positive angle bends the finger inwards for both sides.
        axis = (0.0, -side, 0.0)
        parts = []
        parent, origin = self.palm_link, (side * d.finger_spacing_m, 0.0, 0.02)
        for n in range(d.joints):
            link = f"finger{f}_link{n}"
            visuals = _box_visual(size, (0, 0, d.link_length_m / 2), (0.12, 0.12, 0.14, 1))
            for m, (joint, offset) in enumerate(self.marker_points()[f]):
                if joint == n:
                    visuals += _marker_visual(offset, self._colors[f, m])
            parts.append(
                f'<link name="{link}">{_inertial(d.link_mass_kg, inertia, (0, 0, d.link_length_m / 2))}'
                f"{visuals}{_box_collision(size, (0, 0, d.link_length_m / 2))}</link>"
            )
            parts.append(
                f'<joint name="finger{f}_joint{n}" type="revolute">'
                f'<parent link="{parent}"/><child link="{link}"/>'
                f'<origin xyz="{_xyz(origin)}" rpy="0 0 0"/><axis xyz="{_xyz(axis)}"/>'
                '<limit lower="-1.6" upper="1.6" effort="5" velocity="20"/>'
                '<dynamics damping="0" friction="0"/></joint>'
            )
            parent, origin = link, (0.0, 0.0, d.link_length_m)
        return parts


def _xyz(v: tuple[float, ...]) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _inertial(mass: float, inertia: float, com: tuple[float, ...] = (0, 0, 0)) -> str:
    return (
        f'<inertial><origin xyz="{_xyz(com)}"/><mass value="{mass}"/>'
        f'<inertia ixx="{inertia:.6g}" iyy="{inertia:.6g}" izz="{inertia:.6g}" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )


def _box_visual(size: tuple[float, ...], xyz: tuple[float, ...], rgba: tuple[float, ...]) -> str:
    return (
        f'<visual><origin xyz="{_xyz(xyz)}"/><geometry><box size="{_xyz(size)}"/></geometry>'
        f'<material name="m{abs(hash((size, rgba))) % 10**8}"><color rgba="{_xyz(rgba)}"/></material></visual>'
    )


def _box_collision(size: tuple[float, ...], xyz: tuple[float, ...]) -> str:
    return f'<collision><origin xyz="{_xyz(xyz)}"/><geometry><box size="{_xyz(size)}"/></geometry></collision>'


def _marker_visual(xyz: tuple[float, ...], rgb: np.ndarray) -> str:
    rgba = (*rgb, 1.0)
    return (
        f'<visual><origin xyz="{_xyz(xyz)}"/><geometry><sphere radius="0.0045"/></geometry>'
        f'<material name="marker{abs(hash(tuple(rgba))) % 10**8}"><color rgba="{_xyz(rgba)}"/></material></visual>'
    )


def _fixed_joint(name: str, parent: str, child: str, xyz: tuple[float, ...]) -> str:
    return (
        f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_xyz(xyz)}" rpy="0 0 0"/></joint>'
    )
