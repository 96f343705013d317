"""The 6-UPS platform as a MuJoCo model: an independent check of our closed-form dynamics.

MuJoCo knows nothing of the paper's equations: it gets 13 rigid bodies, their joints and a loop
closure, and computes the dynamics of the tree by its own recursive algorithms. The mechanism:

* the platform: a free body, its mass and full inertia at its origin (the centre of mass);
* each leg i: a cylinder body at A_i on a universal joint (two hinges, the first fixed in the base,
  the second carried by the first, both perpendicular to the home leg direction), and a piston body,
  its child, on a slide joint along the leg (positive = extension, the actuator's axis);
* the loop closed at B_i by an equality ``connect`` between the piston's end and the platform point.

Inertia: the cylinder's centre of mass is c1 from A_i, the piston's is c2 from B_i back along the leg.
The leg's transverse inertia I_xx (the sum of both bodies' moments about their own centres of mass;
both bodies turn together, so the split does not matter) is put on the cylinder. MuJoCo refuses
bodies without inertia, so the axial moments (and the piston's transverse moment, taken out of the
cylinder's so the sum stays I_xx) are ``minimal_inertia``: a universal joint makes a tilted leg spin
about its axis (rate theta1' sin theta2), which costs energy only through that axial moment; its effect
on the leg forces is linear in it: ~1e-11 N at the default on states with 2 rad/s rates (tests).

The state of the whole mechanism for a platform motion is written by this module's own geometry (the
universal-joint angles and the slide from each leg vector, and their first and second time
derivatives). The MuJoCo side never calls our dynamics: only the forward runs (:func:`driven_run`)
take the leg forces they drive MuJoCo with from ``inverse_dynamics``, and the benchmark runs our RK4
(:func:`our_rk4_error`) for the accuracy MuJoCo has to match.

Forward runs use MuJoCo's RK4 with the stiffest constraints its refsafe allows (solref time constant
2 dt, critically damped; solimp 0.9999). Two errors remain, both O(dt^2): ctrl is held over a step
(forces at the step midpoint), and the constraints are soft (closure violation ~ (2 dt)^2).

mujoco is a test/benchmark extra, not a runtime dependency: it is imported inside the functions.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

# MuJoCo refuses moving bodies with a moment of inertia below mjMINVAL = 1e-15 (and fullinertia's
# eigen-decomposition fails near it); 1e-12 kg*m^2 is accepted and negligible (the leg's I_xx is 3.8e-3).
MINIMAL_INERTIA = 1e-12

# solimp: impedance as close to 1 (hard) as MuJoCo allows (mjMAXIMP = 0.9999), flat over the width.
STIFF_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)


_cross = np.cross


class LegLayout(NamedTuple):
    """Home geometry of the legs and the universal-joint axes, base frame (= every body's frame at home)."""

    base_points: np.ndarray  # (6, 3) A_i
    home_lengths: np.ndarray  # (6,) l_i at the home pose
    home_directions: np.ndarray  # (6, 3) s0_i, unit, from A_i to B_i at home: the slide axis
    first_axes: np.ndarray  # (6, 3) a1_i: the hinge fixed in the base, perpendicular to s0_i (horizontal)
    second_axes: np.ndarray  # (6, 3) a2_i = s0_i x a1_i: the hinge carried by the first one


def leg_layout(platform) -> LegLayout:
    """Home leg vectors and universal-joint axes: (a1, a2, s0) is a right-handed orthonormal frame."""
    A = np.asarray(platform.base_points, dtype=float)
    vectors = np.asarray(platform.home_position, dtype=float) + np.asarray(platform.platform_points, dtype=float) - A
    lengths = np.linalg.norm(vectors, axis=1)
    s0 = vectors / lengths[:, None]
    first = _cross(s0, np.array([0.0, 0.0, 1.0]))
    vertical = np.linalg.norm(first, axis=1) < 1e-6  # a vertical leg: any horizontal axis will do
    first[vertical] = _cross(s0[vertical], np.array([1.0, 0.0, 0.0]))
    first /= np.linalg.norm(first, axis=1)[:, None]
    second = _cross(s0, first)
    return LegLayout(A, lengths, s0, first, second)


# -- the model ------------------------------------------------------------------------------------


def _full_inertia(matrix: np.ndarray) -> list[float]:
    """MuJoCo's fullinertia order: ixx iyy izz ixy ixz iyz."""
    I = matrix
    return [float(x) for x in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])]


def _integrator(name: str):
    """An MJCF integrator name ("Euler", "RK4", "implicit", "implicitfast") as mujoco.mjtIntegrator."""
    import mujoco

    try:
        return mujoco.mjtIntegrator.__members__[f"mjINT_{name.upper()}"]
    except KeyError:
        raise ValueError(f"unknown MuJoCo integrator {name!r}") from None


def build_spec(
    platform,
    timestep: float = 1e-4,
    integrator: str = "RK4",
    solref: tuple[float, float] | None = None,
    solimp: tuple[float, ...] = STIFF_SOLIMP,
    minimal_inertia: float = MINIMAL_INERTIA,
    slide_damping: float = 0.0,
):
    """The mechanism as a mujoco.MjSpec. ``solref`` defaults to (2 timestep, 1): the stiffest time
    constant MuJoCo's refsafe allows, critically damped. ``slide_damping`` (N s/m): MuJoCo's viscous
    damping in each leg's slide joint.

    ``spec.to_xml()`` is a readable view, not this model: it writes ~6 significant digits (positions
    move ~3e-7 m, the 1e-12 kg m^2 inertias are lost), so compile the spec itself."""
    import mujoco

    layout = leg_layout(platform)
    if solref is None:
        solref = (2.0 * timestep, 1.0)
    ixx = float(platform.leg_transverse_inertia)
    if ixx <= 2 * minimal_inertia:
        raise ValueError(f"leg_transverse_inertia {ixx!r} too small for MuJoCo's minimum body inertia")
    c1, c2 = float(platform.cylinder_com_distance), float(platform.piston_com_distance)

    spec = mujoco.MjSpec()
    spec.modelname = "stewart_6ups"
    spec.compiler.degree = False  # angles in radians
    spec.compiler.autolimits = True
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE  # there are no geoms

    option = spec.option
    option.timestep = timestep
    option.integrator = _integrator(integrator)
    option.gravity = np.asarray(platform.gravity, dtype=float)
    option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    option.iterations = 100
    option.tolerance = 1e-15
    option.ls_tolerance = 1e-12
    option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    disabled = mujoco.mjtDisableBit
    # Warmstart stays enabled (its bit is not set).
    option.disableflags = disabled.mjDSBL_CONTACT | disabled.mjDSBL_FRICTIONLOSS | disabled.mjDSBL_SPRING
    if not slide_damping:
        option.disableflags |= disabled.mjDSBL_DAMPER

    # Defaults for every joint and equality added below: no passive forces, the constraints' softness.
    default = spec.default
    default.joint.damping[:] = 0.0
    default.joint.armature = 0.0
    default.joint.frictionloss = 0.0
    default.joint.stiffness[:] = 0.0
    default.equality.solref = [float(x) for x in solref]
    default.equality.solimp = [float(x) for x in solimp]

    world = spec.worldbody
    hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
    top = world.add_body(
        name="platform",
        pos=np.asarray(platform.home_position, dtype=float),
        mass=float(platform.platform_mass),
        ipos=[0.0, 0.0, 0.0],
        fullinertia=_full_inertia(np.asarray(platform.platform_inertia, dtype=float)),
        explicitinertial=True,
    )
    top.add_freejoint(name="platform")
    if platform.payload_mass > 0:  # welded to the platform: a body with no joint of its own
        top.add_body(
            name="payload",
            mass=float(platform.payload_mass),
            ipos=np.asarray(platform.payload_com, dtype=float),
            fullinertia=_full_inertia(np.asarray(platform.payload_inertia, dtype=float)),
            explicitinertial=True,
        )
    for i in range(6):
        top.add_site(name=f"B{i + 1}", pos=np.asarray(platform.platform_points[i], dtype=float))

    for i in range(6):
        n = i + 1
        s0 = layout.home_directions[i]
        axial = np.outer(s0, s0)
        transverse = np.eye(3) - axial
        # Both bodies have zero rotation at home, so their frames are the base frame's axes.
        cylinder_inertia = (ixx - minimal_inertia) * transverse + minimal_inertia * axial
        piston_inertia = minimal_inertia * np.eye(3)
        cylinder = world.add_body(
            name=f"cylinder{n}",
            pos=layout.base_points[i],
            mass=float(platform.cylinder_mass),
            ipos=c1 * s0,
            fullinertia=_full_inertia(cylinder_inertia),
            explicitinertial=True,
        )
        cylinder.add_joint(name=f"u{n}a", type=hinge, pos=[0.0, 0.0, 0.0], axis=layout.first_axes[i])
        cylinder.add_joint(name=f"u{n}b", type=hinge, pos=[0.0, 0.0, 0.0], axis=layout.second_axes[i])
        # The piston's frame sits at B_i's home position on the leg; the slide moves it along s0, so at
        # slide q the piston end is l0 + q from A_i (q = l - l0) and its centre of mass, -c2 s0 from the
        # frame, is l - c2 from A_i.
        piston = cylinder.add_body(
            name=f"piston{n}",
            pos=layout.home_lengths[i] * s0,
            mass=float(platform.piston_mass),
            ipos=-c2 * s0,
            fullinertia=_full_inertia(piston_inertia),
            explicitinertial=True,
        )
        piston.add_joint(name=f"slide{n}", type=slide, pos=[0.0, 0.0, 0.0], axis=s0, damping=[float(slide_damping)])
        piston.add_site(name=f"piston_end{n}", pos=[0.0, 0.0, 0.0])

    for n in range(1, 7):
        spec.add_equality(
            name=f"closure{n}",
            type=mujoco.mjtEq.mjEQ_CONNECT,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            name1=f"piston_end{n}",
            name2=f"B{n}",
        )
    for n in range(1, 7):
        motor = spec.add_actuator(name=f"leg{n}", target=f"slide{n}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        motor.set_to_motor()  # force = ctrl (gain 1, no bias, no dynamics)
        motor.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    return spec


def build_model(platform, **options):
    """The compiled mujoco.MjModel of :func:`build_spec` (same keyword options)."""
    return build_spec(platform, **options).compile()


class Addresses(NamedTuple):
    """Where the mechanism's coordinates sit in qpos/qvel, looked up by name."""

    platform_qpos: int  # 7 entries: position, quaternion (w, x, y, z)
    platform_dof: int  # 6 entries: linear velocity (world), angular velocity (body frame)
    hinge_a_qpos: np.ndarray  # (6,)
    hinge_b_qpos: np.ndarray
    slide_qpos: np.ndarray
    hinge_a_dof: np.ndarray
    hinge_b_dof: np.ndarray
    slide_dof: np.ndarray
    piston_bodies: np.ndarray
    platform_body: int
    piston_sites: np.ndarray
    platform_sites: np.ndarray
    actuators: np.ndarray  # actuator of leg i


def addresses(model) -> Addresses:
    def joint(name):
        j = model.joint(name)
        return int(j.qposadr[0]), int(j.dofadr[0])

    a = [joint(f"u{n}a") for n in range(1, 7)]
    b = [joint(f"u{n}b") for n in range(1, 7)]
    s = [joint(f"slide{n}") for n in range(1, 7)]
    p_qpos, p_dof = joint("platform")
    return Addresses(
        p_qpos,
        p_dof,
        np.array([x[0] for x in a]),
        np.array([x[0] for x in b]),
        np.array([x[0] for x in s]),
        np.array([x[1] for x in a]),
        np.array([x[1] for x in b]),
        np.array([x[1] for x in s]),
        np.array([model.body(f"piston{n}").id for n in range(1, 7)]),
        model.body("platform").id,
        np.array([model.site(f"piston_end{n}").id for n in range(1, 7)]),
        np.array([model.site(f"B{n}").id for n in range(1, 7)]),
        np.array([model.actuator(f"leg{n}").id for n in range(1, 7)]),
    )


# -- the mechanism's state from a platform motion (own geometry) -----------------------------------


def _quaternion(rotation: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rotation, dtype=float).ravel())
    return q


def mechanism_state(
    layout: LegLayout,
    model_addresses: Addresses,
    nq: int,
    nv: int,
    platform_points,
    position,
    rotation,
    velocity,
    angular_velocity,
    acceleration,
    angular_acceleration,
):
    """qpos, qvel, qacc of the whole mechanism for one platform state (base-frame twist and its
    derivative), by exact geometry: leg vector L = p + R B - A and its derivatives, then
    theta2 = asin(a1.s), theta1 = atan2(-a2.s, s0.s) (from s = Rot(a1, theta1) Rot(a2, theta2) s0),
    slide = l - l0, each differentiated twice by the chain rule."""
    p, R = np.asarray(position, float), np.asarray(rotation, float)
    v, w = np.asarray(velocity, float), np.asarray(angular_velocity, float)
    a, alpha = np.asarray(acceleration, float), np.asarray(angular_acceleration, float)
    b = np.asarray(platform_points, float) @ R.T  # (6, 3) R B_i
    wb = _cross(w, b)
    L = p + b - layout.base_points
    Ld = v + wb
    Ldd = a + _cross(alpha, b) + _cross(w, wb)

    l = np.linalg.norm(L, axis=1)
    s = L / l[:, None]
    ld = np.sum(s * Ld, axis=1)
    sd = (Ld - ld[:, None] * s) / l[:, None]
    ldd = np.sum(sd * Ld, axis=1) + np.sum(s * Ldd, axis=1)
    sdd = (Ldd - ldd[:, None] * s - 2.0 * ld[:, None] * sd) / l[:, None]

    def local(vectors):  # components along (a1, a2, s0)
        return (
            np.sum(vectors * layout.first_axes, axis=1),
            np.sum(vectors * layout.second_axes, axis=1),
            np.sum(vectors * layout.home_directions, axis=1),
        )

    (x, y, z), (xd, yd, zd), (xdd, ydd, zdd) = local(s), local(sd), local(sdd)
    th2 = np.arcsin(x)
    c, sn = np.cos(th2), np.sin(th2)
    th2d = xd / c
    th2dd = (xdd + sn * th2d**2) / c
    u, ud, udd = -y, -yd, -ydd
    th1 = np.arctan2(u, z)
    r2 = u * u + z * z
    num = z * ud - u * zd
    th1d = num / r2
    th1dd = ((z * udd - u * zdd) * r2 - num * 2.0 * (u * ud + z * zd)) / r2**2

    m = model_addresses
    qpos, qvel, qacc = np.zeros(nq), np.zeros(nv), np.zeros(nv)
    qpos[m.platform_qpos : m.platform_qpos + 3] = p
    qpos[m.platform_qpos + 3 : m.platform_qpos + 7] = _quaternion(R)
    qvel[m.platform_dof : m.platform_dof + 3] = v
    qvel[m.platform_dof + 3 : m.platform_dof + 6] = R.T @ w  # a free joint's angular velocity is in its body frame
    qacc[m.platform_dof : m.platform_dof + 3] = a
    qacc[m.platform_dof + 3 : m.platform_dof + 6] = R.T @ alpha  # d/dt (R^T w) = R^T w' (w x w = 0)
    qpos[m.hinge_a_qpos], qpos[m.hinge_b_qpos], qpos[m.slide_qpos] = th1, th2, l - layout.home_lengths
    qvel[m.hinge_a_dof], qvel[m.hinge_b_dof], qvel[m.slide_dof] = th1d, th2d, ld
    qacc[m.hinge_a_dof], qacc[m.hinge_b_dof], qacc[m.slide_dof] = th1dd, th2dd, ldd
    return qpos, qvel, qacc


def _sample_arrays(sample):
    """The six arrays of a TrajectorySample as (N, ...) arrays."""
    fields = [np.asarray(x, dtype=float) for x in sample]
    n = int(np.prod(fields[0].shape[:-1])) if fields[0].ndim > 1 else 1
    return [f.reshape((n,) + f.shape[f.ndim - (2 if k == 1 else 1) :]) for k, f in enumerate(fields)]


# -- inverse dynamics -------------------------------------------------------------------------------


class InverseDynamicsResult(NamedTuple):
    tau: np.ndarray  # (N, 6) slide forces, N, + = extension
    constraint_forces: np.ndarray  # (N, 18) lambda, the connect forces (MuJoCo's Jacobian sign)
    closure_residual: np.ndarray  # (N,) max |piston end - B_i|, m: the pose is consistent
    velocity_residual: np.ndarray  # (N,) max |Jc qvel|, m/s
    acceleration_residual: np.ndarray  # (N,) max |Jc qacc + Jc' qvel|, m/s^2
    efc_jacobian_mismatch: np.ndarray  # (N,) max |efc_J - Jc| (MuJoCo's own constraint rows vs ours)


def mujoco_inverse_dynamics_full(platform, model, sample, wrench=None) -> InverseDynamicsResult:
    """Leg forces from MuJoCo for a prescribed platform motion, with the consistency residuals.

    MuJoCo's soft constraints make ``mj_inverse`` return forces that depend on solref/solimp, so the
    closed loop is solved here as hard: with qpos, qvel and qacc of the whole mechanism (24 dofs) set
    from the motion, M qacc + qfrc_bias = B tau + Jc^T lambda is a square 24 x 24 system for the six
    slide forces tau and the 18 connect forces lambda. M (mj_fullM) and qfrc_bias (Coriolis,
    centrifugal, gravity) come from mj_forward; Jc = d(piston end - B_i)/dq from mj_jac. ``wrench``
    [f; n] (world frame) goes into xfrc_applied of the platform body, at its centre of mass (the
    platform frame's origin without a payload); MuJoCo maps it to generalised forces itself."""
    import mujoco

    layout = leg_layout(platform)
    adr = addresses(model)
    data = mujoco.MjData(model)
    nv = model.nv
    P, R, V, W, Acc, Alpha = _sample_arrays(sample)
    n = P.shape[0]
    M = np.zeros((nv, nv))
    Jc = np.zeros((18, nv))
    Jc_dot = np.zeros((18, nv))
    jp1, jp2 = np.zeros((3, nv)), np.zeros((3, nv))
    system = np.zeros((nv, nv))
    system[adr.slide_dof, np.arange(6)] = 1.0  # B: the six slide forces
    out = InverseDynamicsResult(*(np.zeros((n, k)) for k in (6, 18)), *(np.zeros(n) for _ in range(4)))
    for k in range(n):
        qpos, qvel, qacc = mechanism_state(
            layout, adr, model.nq, nv, platform.platform_points, P[k], R[k], V[k], W[k], Acc[k], Alpha[k]
        )
        data.qpos[:], data.qvel[:] = qpos, qvel
        if wrench is not None:
            data.xfrc_applied[adr.platform_body] = np.asarray(wrench, dtype=float)
        mujoco.mj_forward(model, data)  # kinematics, com velocities, M, qfrc_bias, efc_J
        mujoco.mj_fullM(model, data, M)
        gap = 0.0
        for i in range(6):
            point = data.site_xpos[adr.platform_sites[i]]
            gap = max(gap, float(np.max(np.abs(data.site_xpos[adr.piston_sites[i]] - point))))
            mujoco.mj_jac(model, data, jp1, None, point, adr.piston_bodies[i])
            mujoco.mj_jac(model, data, jp2, None, point, adr.platform_body)
            Jc[3 * i : 3 * i + 3] = jp1 - jp2
            mujoco.mj_jacDot(model, data, jp1, None, point, adr.piston_bodies[i])
            mujoco.mj_jacDot(model, data, jp2, None, point, adr.platform_body)
            Jc_dot[3 * i : 3 * i + 3] = jp1 - jp2
        system[:, 6:] = Jc.T
        # The forces MuJoCo adds to the smooth dynamics besides the actuators': xfrc_applied mapped by
        # its Jacobian, and the passive forces (the slide joints' damping, where it is set).
        applied = data.qfrc_smooth + data.qfrc_bias - data.qfrc_actuator
        solution = np.linalg.solve(system, M @ qacc + data.qfrc_bias - applied)
        out.tau[k] = solution[:6]
        out.constraint_forces[k] = solution[6:]
        out.closure_residual[k] = gap
        out.velocity_residual[k] = np.max(np.abs(Jc @ qvel))
        out.acceleration_residual[k] = np.max(np.abs(Jc @ qacc + Jc_dot @ qvel))
        if data.nefc == 18:
            efc = np.asarray(data.efc_J).reshape(data.nefc, nv)
            out.efc_jacobian_mismatch[k] = np.max(np.abs(efc - Jc))
        else:
            out.efc_jacobian_mismatch[k] = np.inf
    return out


def mujoco_inverse_dynamics(platform, model, sample) -> np.ndarray:
    """Leg forces tau (N, 6), N, + = extension, that MuJoCo's mechanism needs for the motion in
    ``sample`` (a TrajectorySample, scalar or batched); see :func:`mujoco_inverse_dynamics_full`."""
    return mujoco_inverse_dynamics_full(platform, model, sample).tau


# -- forward simulation ------------------------------------------------------------------------------


class MujocoForwardRun(NamedTuple):
    times: np.ndarray  # (n,) s, after each step
    position_error: np.ndarray  # (n,) |p_mujoco - p_prescribed|, m
    orientation_error: np.ndarray  # (n,) angle of R_prescribed^T R_mujoco, rad
    closure_violation: np.ndarray  # (n,) max |piston end - B_i| over the legs, m
    timestep: float
    us_per_step: float  # wall time of the stepping loop (ctrl assignment + mj_step), microseconds


def _rotation_angles(q_sim: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Angles (rad) between unit quaternions (n, 4), accurate for small angles."""
    # |q1 - q2| = 2 sin(angle / 4) for unit quaternions in the same hemisphere.
    diff = np.minimum(np.linalg.norm(q_sim - q_ref, axis=1), np.linalg.norm(q_sim + q_ref, axis=1))
    return 4.0 * np.arcsin(np.clip(diff / 2.0, 0.0, 1.0))


class DrivenRun(NamedTuple):
    """A model, its data at the trajectory's initial state and our forces as controls."""

    model: object  # mujoco.MjModel
    data: object  # mujoco.MjData
    controls: np.ndarray  # (steps, nu): one per step; for hold="stages" (2 steps + 1, nu) on t = j dt/2
    addresses: Addresses
    hold: str


HOLDS = ("midpoint", "start", "stages")


def driven_run(
    platform, trajectory, duration, timestep, force_platform=None, hold="midpoint", **model_options
) -> DrivenRun:
    """Set up a forward run driven by OUR leg forces: ``inverse_dynamics`` of ``force_platform``
    (default ``platform``) along ``trajectory``.

    MuJoCo's RK4 holds ctrl over a step. ``hold="midpoint"`` takes the forces at the step's midpoint
    (the zero-order hold is then a midpoint rule: second order); ``"start"`` at its start (first
    order: a dt/2 lag in force, which this open-loop unstable system accumulates). ``"stages"`` gives
    every RK4 stage the force at its own time (t, t + dt/2, t + dt) through ``mjcb_control``, as our
    RK4 does: what is left is MuJoCo's constraint softness (slower: a Python callback per stage)."""
    import mujoco

    from stewart_ros.model.dynamics import inverse_dynamics

    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {HOLDS}, got {hold!r}")
    model = build_model(platform, timestep=timestep, **model_options)
    data = mujoco.MjData(model)
    adr = addresses(model)
    steps = int(round(duration / timestep))
    if hold == "stages":
        times = np.arange(2 * steps + 1) * (0.5 * timestep)
    else:
        times = (np.arange(steps) + (0.5 if hold == "midpoint" else 0.0)) * timestep
    controls = np.zeros((times.size, model.nu))
    controls[:, adr.actuators] = inverse_dynamics(force_platform or platform, *trajectory(times))
    qpos, qvel, _ = mechanism_state(
        leg_layout(platform), adr, model.nq, model.nv, platform.platform_points, *trajectory(0.0)
    )
    data.qpos[:], data.qvel[:] = qpos, qvel
    data.time = 0.0
    mujoco.mj_forward(model, data)
    return DrivenRun(model, data, controls, adr, hold)


def _stage_controls(run: DrivenRun):
    """An mjcb_control callback setting ctrl to the force at the stage's time (a half-step grid)."""
    half = 0.5 * run.model.opt.timestep
    controls = run.controls

    def control(model, data):
        data.ctrl[:] = controls[min(int(round(data.time / half)), len(controls) - 1)]

    return control


def simulate_forward(
    platform,
    trajectory,
    duration: float = 0.5,
    timestep: float = 1e-4,
    force_platform=None,
    hold: str = "midpoint",
    **model_options,
) -> MujocoForwardRun:
    """Run MuJoCo's forward dynamics driven by OUR leg forces (see :func:`driven_run`) from the
    trajectory's initial state, and compare the platform's motion with the prescribed one."""
    import mujoco

    run = driven_run(platform, trajectory, duration, timestep, force_platform, hold, **model_options)
    model, data, controls, adr = run.model, run.data, run.controls, run.addresses
    steps = int(round(duration / timestep))
    pose = np.empty((steps, 7))
    sites = np.empty((steps, 2, 6, 3))
    ctrl, qp, xpos = data.ctrl, data.qpos, data.site_xpos
    a = adr.platform_qpos
    stagewise = hold == "stages"
    if stagewise:
        mujoco.set_mjcb_control(_stage_controls(run))
    try:
        begin = time.perf_counter()
        for k in range(steps):
            if not stagewise:
                ctrl[:] = controls[k]
            mujoco.mj_step(model, data)
            pose[k] = qp[a : a + 7]
            sites[k, 0] = xpos[adr.piston_sites]
            sites[k, 1] = xpos[adr.platform_sites]
        elapsed = time.perf_counter() - begin
    finally:
        if stagewise:
            mujoco.set_mjcb_control(None)

    times = (np.arange(steps) + 1) * timestep
    reference = trajectory(times)
    q_ref = np.array([_quaternion(r) for r in reference.rotation])
    return MujocoForwardRun(
        times,
        np.linalg.norm(pose[:, :3] - reference.position, axis=1),
        _rotation_angles(pose[:, 3:], q_ref),
        np.max(np.linalg.norm(sites[:, 0] - sites[:, 1], axis=2), axis=1),
        timestep,
        1e6 * elapsed / steps,
    )


def time_mj_step(run: DrivenRun, max_steps: int = 5000, repeats: int = 3) -> float:
    """Wall time (µs per step, best of ``repeats``) of ctrl assignment + mj_step along a driven run
    with ctrl held over each step (the Python call adds well under 1 µs to MuJoCo's own cost)."""
    import mujoco

    if run.hold == "stages":
        raise ValueError("time_mj_step times held controls; a stage callback would time Python")
    model, data = run.model, mujoco.MjData(run.model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, run.data, initial, spec)
    controls = run.controls[:max_steps]
    best = np.inf
    for _ in range(repeats):
        mujoco.mj_setState(model, data, initial, spec)
        mujoco.mj_forward(model, data)
        ctrl = data.ctrl
        begin = time.perf_counter()
        for u in controls:
            ctrl[:] = u
            mujoco.mj_step(model, data)
        best = min(best, (time.perf_counter() - begin) / len(controls))
    return 1e6 * best


def our_rk4_error(platform, trajectory, duration: float, dt: float = 1e-3) -> tuple[float, float]:
    """Max position (m) and orientation (rad) error of OUR RK4 at ``dt`` driven by our inverse
    dynamics along ``trajectory``: the accuracy MuJoCo is asked to match."""
    from stewart_ros.model.dynamics import inverse_dynamics
    from stewart_ros.model.integrators import integrate
    from stewart_ros.model.state import PlatformState

    times = np.arange(int(round(duration / dt)) + 1) * dt
    start = trajectory(0.0)
    solution = integrate(
        platform,
        PlatformState(start.position, start.rotation, start.velocity, start.angular_velocity),
        lambda t: inverse_dynamics(platform, *trajectory(t)),
        times,
        dt=dt,
        method="rk4",
    )
    reference = trajectory(times)
    q_ours = np.array([_quaternion(r) for r in solution.rotation])
    q_ref = np.array([_quaternion(r) for r in reference.rotation])
    return (
        float(np.max(np.linalg.norm(solution.position - reference.position, axis=1))),
        float(np.max(_rotation_angles(q_ours, q_ref))),
    )


def mujoco_step_benchmark(
    platform,
    timesteps=(1e-3, 1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6),
    duration: float = 0.5,
    target_error: float | None = None,
    trajectory=None,
    stagewise_min_timestep: float = 5e-5,
) -> dict:
    """MuJoCo's cost at our accuracy: the timestep MuJoCo's RK4 needs to follow Section IV as closely
    as our RK4 at dt = 1 ms does, and its mj_step wall time there.

    ``target_error`` (m) defaults to our RK4's own max position error at 1 ms over the same
    ``duration`` (measured here: ~3e-13 m over 0.5 s, ~2e-11 m over 1 s; the mechanism is open-loop
    unstable, so errors grow fast with time). For each timestep: MuJoCo driven by our forces (held
    at the step midpoints, the stiffest constraints refsafe allows) over ``duration`` s, its max
    position error (m), orientation error (rad) and loop-closure violation (m), the wall time of
    mj_step (µs), and for timesteps >= ``stagewise_min_timestep`` the position error with the force
    given per RK4 stage (the constraint-softness floor). ``selected`` is the largest listed timestep
    within the target (or the most accurate one; ``target_reached`` says which); ``fitted_timestep``
    is what the power law error = C dt^order fitted to the rows predicts for the target."""
    import mujoco

    from stewart_ros.model.trajectories import PaperSectionIV

    trajectory = trajectory or PaperSectionIV(platform.home_position)
    ours_position, ours_orientation = our_rk4_error(platform, trajectory, duration)
    if target_error is None:
        target_error = ours_position
    rows = []
    for dt in timesteps:
        run = driven_run(platform, trajectory, duration, dt)
        forward = simulate_forward(platform, trajectory, duration=duration, timestep=dt)
        stagewise = None
        if dt >= stagewise_min_timestep:
            stagewise = float(simulate_forward(platform, trajectory, duration, dt, hold="stages").position_error.max())
        rows.append(
            {
                "timestep": float(dt),
                "steps": int(run.controls.shape[0]),
                "position_error_m": float(forward.position_error.max()),
                "orientation_error_rad": float(forward.orientation_error.max()),
                "closure_violation_m": float(forward.closure_violation.max()),
                "position_error_stagewise_m": stagewise,
                "mj_step_us": time_mj_step(run),
            }
        )
    reached = [r for r in rows if r["position_error_m"] <= target_error]
    selected = max(reached, key=lambda r: r["timestep"]) if reached else min(rows, key=lambda r: r["position_error_m"])
    order, log_c = np.polyfit(np.log([r["timestep"] for r in rows]), np.log([r["position_error_m"] for r in rows]), 1)
    table = "\n".join(
        [
            "",
            "    timestep s   steps   position m   orientation rad   closure m   position m (forces per stage)   mj_step us",
        ]
        + [
            f"    {r['timestep']:10.1e} {r['steps']:7d} {r['position_error_m']:12.2e} {r['orientation_error_rad']:17.2e}"
            f" {r['closure_violation_m']:11.2e} "
            + (
                f"{r['position_error_stagewise_m']:31.2e}"
                if r["position_error_stagewise_m"] is not None
                else f"{'-':>31s}"
            )
            + f" {r['mj_step_us']:12.1f}"
            for r in rows
        ]
    )
    return {
        "mujoco_version": mujoco.__version__,
        "integrator": "RK4",
        "trajectory": type(trajectory).__name__,
        "duration_s": duration,
        "our_rk4_dt": 1e-3,
        "our_rk4_position_error_m": ours_position,
        "our_rk4_orientation_error_rad": ours_orientation,
        "target_position_error_m": float(target_error),
        "target_reached": bool(reached),
        "rows": rows,
        "selected": selected,
        "timestep": selected["timestep"],
        "mj_step_us": selected["mj_step_us"],
        # Wall time per simulated second at the selected timestep.
        "us_per_simulated_second": selected["mj_step_us"] / selected["timestep"],
        "error_order": float(order),
        "fitted_timestep": float(np.exp((np.log(target_error) - log_c) / order)),
        # The measured row that meets the target (None when none does), under the names the
        # benchmark script reads.
        "needed_timestep": selected["timestep"] if reached else None,
        "us_per_step_at_needed_timestep": selected["mj_step_us"] if reached else None,
        "table": table,
    }
