"""A MuJoCo Ant that carries its own sensors (optional extra ``sgreward[mujoco]``).

:class:`SensorAntEnv` is Gymnasium's Ant-v5 with sensors added to its model through
:class:`mujoco.MjSpec` (MuJoCo >= 3.3) and read at every physics sub-step, so that each
action yields the stream of inputs SGR evaluates: ``info["sensors"]``, shape
``(frame_skip, 10)`` (5 sub-steps of 10 ms per action by default), in the order of
:data:`SENSOR_NAMES` (also in ``info["sensor_names"]``):

==============  ====================================================================  =====
name            reading (per physics sub-step)                                        unit
==============  ====================================================================  =====
``accel``       norm of the torso accelerometer (an IMU site at the torso's centre;     m/s^2
                9.81 at rest: it measures specific force)
``gyro``        norm of the torso gyro                                                  rad/s
``torso_touch`` normal contact force on the torso (touch site: sphere of 0.26 m           N
                around the 0.25 m torso), i.e. the Ant lies on its body
``foot_1..4``   normal contact force at the tip of leg 1..4 (touch site: sphere of        N
                0.12 m at the end of the ankle capsule; the legs as Ant-v5's hip_1..4)
``torque``      largest absolute actuator force of the 8 motors (``actuatorfrc``)        N m
``joint_limit`` sum of the absolute joint-limit forces of the 8 hinges (``jointlimitfrc``) N m
``motor_temp``  motor-temperature proxy: the hottest of 8 first-order heating models      deg C
                (below), since MuJoCo simulates no heat
==============  ====================================================================  =====

Motor-temperature proxy (documented model, not physics): each motor's winding temperature
``T_i`` (deg C) follows ``tau dT_i/dt = T_amb + kappa u_i^2 - T_i`` with the motor's control
``u_i`` in [-1, 1] (Joule heating goes as current squared; current as torque as control),
``T_amb = 25`` deg C, ``kappa = 60`` deg C at sustained full control and ``tau = 5`` s,
integrated exactly over each sub-step. It starts at ``T_amb`` at every reset.

Importing :mod:`sgreward.envs` registers ``"sgreward/SensorAnt-v0"`` (1000 steps per
episode, as Ant-v5) without importing MuJoCo; ``gymnasium.make`` imports it::

    import gymnasium
    import sgreward.envs

    env = gymnasium.make("sgreward/SensorAnt-v0")
    obs, info = env.reset(seed=0)
    obs, r, terminated, truncated, info = env.step(env.action_space.sample())
    info["sensors"].shape    # (5, 10)

Every keyword of Ant-v5 (``healthy_reward``, ``terminate_when_unhealthy``,
``contact_cost_weight``, ``frame_skip``, ...) passes through; ``capture_sensors=False``
steps the physics as Ant-v5 does and puts no sensors in ``info`` (to measure their cost).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from numpy.typing import NDArray

from sgreward.errors import ConfigError

__all__ = [
    "AMBIENT_C",
    "HEATING_C",
    "HEATING_TAU_S",
    "SENSOR_NAMES",
    "SENSOR_UNITS",
    "SensorAntEnv",
    "TrotGait",
    "sensor_model",
]

SENSOR_NAMES: tuple[str, ...] = (
    "accel",
    "gyro",
    "torso_touch",
    "foot_1",
    "foot_2",
    "foot_3",
    "foot_4",
    "torque",
    "joint_limit",
    "motor_temp",
)
"""The sensors of :class:`SensorAntEnv`, in the column order of ``info["sensors"]``."""

SENSOR_UNITS: dict[str, str] = {
    "accel": "m/s^2",
    "gyro": "rad/s",
    "torso_touch": "N",
    "foot_1": "N",
    "foot_2": "N",
    "foot_3": "N",
    "foot_4": "N",
    "torque": "N m",
    "joint_limit": "N m",
    "motor_temp": "deg C",
}
"""The unit of each sensor's reading."""

AMBIENT_C = 25.0
"""Ambient (and reset) motor temperature of the heating proxy, deg C."""
HEATING_C = 60.0
"""Steady-state temperature rise at sustained full control (``|u| = 1``), deg C."""
HEATING_TAU_S = 5.0
"""Thermal time constant of the heating proxy, s."""

_LEGS = ("left_ankle_geom", "right_ankle_geom", "third_ankle_geom", "fourth_ankle_geom")
_HINGES = tuple(f"{part}_{i}" for i in (4, 1, 2, 3) for part in ("hip", "ankle"))
_TORSO_SITE_RADIUS = 0.26
_FOOT_SITE_RADIUS = 0.12


def sensor_model(xml_path: str) -> mujoco.MjModel:
    """Compile an Ant model with SGR's sensors added through :class:`mujoco.MjSpec`.

    Adds an IMU site (accelerometer and gyro) and a touch site on the torso, a touch site
    at each leg's tip, and ``actuatorfrc`` / ``jointlimitfrc`` sensors for the 8 motors and
    hinges, in the raw ``sensordata`` order that :class:`SensorAntEnv` reduces to
    :data:`SENSOR_NAMES`.

    Args:
        xml_path: An Ant model with Ant-v5's bodies, geoms, joints and actuators.

    Returns:
        The compiled model.

    Raises:
        ConfigError: If the model lacks a body, geom or joint the sensors attach to.
    """
    spec = mujoco.MjSpec.from_file(xml_path)
    torso = spec.body("torso")
    if torso is None:
        raise ConfigError(f"{xml_path}: no body 'torso' to put the IMU and touch sites on")
    imu = torso.add_site(name="sgr_imu", pos=[0.0, 0.0, 0.0], size=[0.01, 0.01, 0.01])
    torso_pad = torso.add_site(
        name="sgr_torso_touch", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[_TORSO_SITE_RADIUS, 0, 0]
    )
    spec.add_sensor(
        name="sgr_accel", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=imu.name,
    )  # fmt: skip
    spec.add_sensor(
        name="sgr_gyro", type=mujoco.mjtSensor.mjSENS_GYRO,
        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=imu.name,
    )  # fmt: skip
    spec.add_sensor(
        name="sgr_torso_touch", type=mujoco.mjtSensor.mjSENS_TOUCH,
        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=torso_pad.name,
    )  # fmt: skip
    for i, geom_name in enumerate(_LEGS, start=1):
        geom = spec.geom(geom_name)
        if geom is None:
            raise ConfigError(f"{xml_path}: no geom {geom_name!r} (leg {i}) for a foot sensor")
        tip = np.asarray(geom.fromto[3:], dtype=float)
        pad = geom.parent.add_site(
            name=f"sgr_foot_{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[_FOOT_SITE_RADIUS, 0, 0], pos=tip.tolist(),
        )  # fmt: skip
        spec.add_sensor(
            name=f"sgr_foot_{i}", type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=pad.name,
        )  # fmt: skip
    for k, actuator in enumerate(spec.actuators):
        if not actuator.name:  # Ant-v5's motors are unnamed; sensors refer by name
            actuator.name = f"motor_{k}"
        spec.add_sensor(
            name=f"sgr_torque_{k}", type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
            objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=actuator.name,
        )  # fmt: skip
    for joint_name in _HINGES:
        if spec.joint(joint_name) is None:
            raise ConfigError(f"{xml_path}: no joint {joint_name!r} for a joint-limit sensor")
        spec.add_sensor(
            name=f"sgr_limit_{joint_name}", type=mujoco.mjtSensor.mjSENS_JOINTLIMITFRC,
            objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=joint_name,
        )  # fmt: skip
    return spec.compile()


class SensorAntEnv(AntEnv):
    """Ant-v5 with accelerometer, gyro, touch, torque, joint-limit and temperature sensors.

    Args:
        capture_sensors: Read the sensors at every physics sub-step into
            ``info["sensors"]`` (``False``: step as Ant-v5, no sensors in ``info``).
        **kwargs: Ant-v5's keyword arguments (``xml_file``, ``frame_skip``,
            ``healthy_reward``, ``terminate_when_unhealthy``, ``contact_cost_weight``, ...).
    """

    def __init__(self, capture_sensors: bool = True, **kwargs: Any):
        self.capture_sensors = bool(capture_sensors)
        self._temperature = np.full(8, AMBIENT_C)
        super().__init__(**kwargs)
        self._nu = int(self.model.nu)
        if self._nu != len(_HINGES):
            raise ConfigError(f"SensorAntEnv: the model has {self._nu} actuators, expected 8")
        self._temperature = np.full(self._nu, AMBIENT_C)
        self._raw = np.empty((self.frame_skip, int(self.model.nsensordata)))
        self._cooling = 1.0 - np.exp(-float(self.model.opt.timestep) / HEATING_TAU_S)
        self._gear = np.abs(self.model.actuator_gear[:, 0]).copy()  # actuator force -> N m

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = sensor_model(self.fullpath)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def _step_mujoco_simulation(self, ctrl: Any, n_frames: int) -> None:
        if not self.capture_sensors:
            super()._step_mujoco_simulation(ctrl, n_frames)
            return
        self.data.ctrl[:] = ctrl
        if self._raw.shape[0] != n_frames:
            self._raw = np.empty((n_frames, int(self.model.nsensordata)))
        for j in range(n_frames):
            mujoco.mj_step(self.model, self.data)
            self._raw[j] = self.data.sensordata
        mujoco.mj_rnePostConstraint(self.model, self.data)

    def _readings(self) -> NDArray[np.float64]:
        """Reduce the sub-steps' raw ``sensordata`` to :data:`SENSOR_NAMES`, shape (F, 10)."""
        raw, nu = self._raw, self._nu
        out = np.empty((raw.shape[0], len(SENSOR_NAMES)))
        out[:, 0] = np.linalg.norm(raw[:, 0:3], axis=1)
        out[:, 1] = np.linalg.norm(raw[:, 3:6], axis=1)
        out[:, 2:7] = raw[:, 6:11]
        out[:, 7] = np.abs(raw[:, 11 : 11 + nu] * self._gear).max(axis=1)
        out[:, 8] = np.abs(raw[:, 11 + nu : 11 + 2 * nu]).sum(axis=1)
        u2 = np.square(np.clip(self.data.ctrl, -1.0, 1.0))
        target = AMBIENT_C + HEATING_C * u2
        for j in range(raw.shape[0]):
            self._temperature += (target - self._temperature) * self._cooling
            out[j, 9] = self._temperature.max()
        return out

    def step(  # type: ignore[override]  # gymnasium types info as dict[str, float64]
        self, action: Any
    ) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Ant-v5's step; with sensor capture, ``info["sensors"]`` (frame_skip, 10) too."""
        obs, reward, terminated, truncated, info = super().step(action)
        if self.capture_sensors:
            info["sensors"] = self._readings()
            info["sensor_names"] = SENSOR_NAMES
        return obs, reward, terminated, truncated, info

    def reset_model(self) -> Any:
        """Ant-v5's reset; the motors cool to ambient temperature."""
        self._temperature[:] = AMBIENT_C
        return super().reset_model()


@dataclass(frozen=True)
class TrotGait:
    """A scripted walk for :class:`SensorAntEnv`: normal operation for logs and tests.

    Each hinge tracks ``centre + half_range * amplitude * sin(omega t + phase_leg + offset)``
    (``offset`` 0 for hips, pi/2 for ankles) with a PD law ``u = kp (q* - q) - kd dq/dt``
    clipped to [-1, 1]. The constants were found by random search for forward speed
    without falling over three reset seeds (400 steps each); the Ant then walks at
    0.1-1.0 m/s over 1000 steps without falling on reset seeds 0-4. It is a stand-in for
    a trained policy, not a good gait.

    Attributes:
        omega: Gait frequency, rad/s.
        hip_amplitude: Hip swing as a share of the hip's half range.
        ankle_amplitude: Ankle lift as a share of the ankle's half range.
        kp: Proportional gain, control per rad.
        kd: Derivative gain, control per rad/s.
        phases: Phase of legs 1-4, rad.
    """

    omega: float = 9.255615413394258
    hip_amplitude: float = 0.641727383311498
    ankle_amplitude: float = 0.9511012728117646
    kp: float = 3.1231250234361143
    kd: float = 0.1451432270880672
    phases: tuple[float, float, float, float] = (
        1.0543428453255388,
        3.8231033442725715,
        3.99881558392995,
        1.4922788950007044,
    )

    def action(self, env: SensorAntEnv, step: int) -> NDArray[np.float32]:
        """The control for the env's current state at action ``step`` of the episode."""
        m, d = env.model, env.data
        joints = m.actuator_trnid[:, 0]
        lo, hi = m.jnt_range[joints].T
        hip = np.array([m.joint(j).name.startswith("hip") for j in joints])
        leg = np.array([int(m.joint(j).name.rsplit("_", 1)[1]) for j in joints])
        phase = np.asarray(self.phases)[leg - 1] + np.where(hip, 0.0, np.pi / 2)
        amplitude = np.where(hip, self.hip_amplitude, self.ankle_amplitude)
        target = (lo + hi) / 2 + (hi - lo) / 2 * amplitude * np.sin(
            self.omega * step * env.dt + phase
        )
        q, dq = d.qpos[m.jnt_qposadr[joints]], d.qvel[m.jnt_dofadr[joints]]
        u: NDArray[np.float32] = np.clip(self.kp * (target - q) - self.kd * dq, -1.0, 1.0).astype(
            np.float32
        )
        return u
