"""Load torque M_dz on each arm output shaft: drive load-torque observer or shaft sensor.

The paper measures M_dz "with a simple one-component sensor or a drive
load-torque observer". Both are here (``TorqueObserverConfig.kind``):

``observer`` — a generalised-momentum observer of the *drive* subsystem, one
per joint. The subsystem is the rotor + gearbox seen from the output shaft:
its momentum is p = N² I_rotor v, its input the drive's torque u (command,
clipped, minus the nominal friction model — what the drive knows), and the
torque it loses to the load is M_dz: ṗ = u - M_dz. The observer

    M̂_dz = K_O [ ∫(u - M̂_dz) dt - (p - p_0) ]

obeys dM̂_dz/dt = K_O (M_dz - M̂_dz): a first-order lag of bandwidth K_O on the
true load torque, whatever the arm, the vehicle or the water do. This is the
GMO r = K_O[p - p_0 - ∫(τ + Cᵀq̇ - g + r)dt] with the drive as the "robot"
(C = 0, g = 0, r = -M_dz), chosen over the arm rows of the full floating-base
dynamics because (i) it yields M_dz, the quantity of the paper's split
M_dz = M_wz + M_ez, whose model part M_wz the ForceEstimator computes from the
underwater inverse dynamics — a full-model GMO would already subtract a model
of the links and water and leave nothing for it; (ii) it needs no model of the
vehicle's motion or the hydrodynamics (which on a floating base enter every
arm row); (iii) it costs a few 6-vector operations per step.

Discrete at ``period_s``: over each step the plant integrates
p_k - p_{k-1} = h (u_{k-1} - M_dz), so d_k = u_{k-1} - (p_k - p_{k-1}) / h is
the step's mean load torque and M̂_k = M̂_{k-1} + a (d_k - M̂_{k-1}),
a = 1 - exp(-K_O h), the exact discretisation of the lag.

``sensor`` — a one-axis torque sensor on each output shaft: the true shaft
torque (``JointDrives.shaft_torque``) sampled at ``period_s`` plus white
Gaussian noise. The noise of sample k is drawn from
``np.random.default_rng([seed, k])``: a pure function of the seed and the sample
index, so every simulation of the diagram, and every copy of a context, sees the
same noise.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from uuv_drake.plant.drives import ARM_JOINT_NAMES, JointDrivesConfig, drive_output_torque
from uuv_drake.schema import param


@dataclasses.dataclass
class TorqueObserverConfig:
    """How the load torque M_dz on the arm's output shafts is obtained."""

    kind: str = param("observer", choices=("observer", "sensor"))
    """'observer' (drive load-torque / momentum observer) or 'sensor' (shaft sensor + noise)."""
    bandwidth_radps: float = param(40.0, "rad/s", gt=0)
    """Observer gain K_O: the estimate lags the load torque with time constant 1/K_O [rad/s].
    Faster, its estimate lets the tool-on-surface contact mode (22-26 Hz) ring through the
    force loop; slower, the force estimate and the arm's wrench fed to the stabiliser
    lag the ramps."""
    period_s: float = param(1e-3, "s", gt=0)
    """Update period [s]."""
    sensor_noise_std_Nm: list[float] = param([0.2, 0.4, 0.2, 0.05, 0.05, 0.05], "N·m", length=6,
                                             ge=0)
    """Sensor variant: standard deviation of the per-sample torque noise [N m]."""


class TorqueObserver(LeafSystem):
    """Load torque M_dz on the six arm output shafts, observed or sensed (discrete).

    Input ports (kind 'observer'):
      motor_torque_command (6,)  the drive's torque command at the output shaft [N m]
      arm_state (12,)            arm [q; v] [rad, rad/s]
    Input ports (kind 'sensor'):
      shaft_torque (6,)          true shaft torque (JointDrives.shaft_torque) [N m]
    Output ports:
      tau_load_observed (6,)     M_dz: torque the shaft delivers to the link, positive
                                 along the joint axis (= drive torque in static balance) [N m]
    """

    def __init__(self, config: TorqueObserverConfig, drives: JointDrivesConfig, *, seed: int = 0):
        """``drives`` is the drive model the observer assumes (nominal friction, limits, N² I);
        ``seed`` seeds the sensor variant's noise (the diagram passes the scenario's)."""
        super().__init__()
        if config.kind not in ("observer", "sensor"):
            raise ValueError(f"TorqueObserverConfig.kind '{config.kind}': use 'observer' or 'sensor'")
        n = len(ARM_JOINT_NAMES)
        self._n = n
        self._config = config
        self._h = config.period_s
        self._alpha = 1.0 - np.exp(-config.bandwidth_radps * config.period_s)
        self._drives = drives
        self._reflected = drives.reflected_inertia_kgm2()
        self._estimate = self.DeclareDiscreteState(n)
        if config.kind == "observer":
            self._command = self.DeclareVectorInputPort(name="motor_torque_command", size=n)
            self._arm_state = self.DeclareVectorInputPort(name="arm_state", size=2 * n)
            # The previous step's drive momentum p = N² I v and drive torque u.
            self._momentum = self.DeclareDiscreteState(n)
            self._drive_torque = self.DeclareDiscreteState(n)
            self.DeclareInitializationDiscreteUpdateEvent(update=self._initialize_observer)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=config.period_s, offset_sec=0.0, update=self._update_observer
            )
        else:
            self._shaft = self.DeclareVectorInputPort(name="shaft_torque", size=n)
            self._noise_std = np.asarray(config.sensor_noise_std_Nm, dtype=float)
            self._seed = int(seed)
            self.DeclareInitializationDiscreteUpdateEvent(update=self._update_sensor)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=config.period_s, offset_sec=0.0, update=self._update_sensor
            )
        self.DeclareStateOutputPort("tau_load_observed", self._estimate)

    @property
    def lag_bandwidth_radps(self) -> float:
        """Bandwidth of the first-order lag between the true load torque and the output
        [rad/s]: K_O for the observer, 0 (none) for the sensor. The force estimator puts
        its model torques through the same lag."""
        return self._config.bandwidth_radps if self._config.kind == "observer" else 0.0

    def sensor_noise(self, step: int) -> np.ndarray:
        """The sensor's noise on sample ``step`` (t = step · period_s) [N m]."""
        rng = np.random.default_rng([self._seed, int(step)])
        return self._noise_std * rng.standard_normal(self._n)

    def _initialize_observer(self, context: Context, state: DiscreteValues) -> None:
        # The drive in static balance: M̂_dz = u(0).
        v = self._arm_state.Eval(context)[self._n :]
        u = drive_output_torque(self._command.Eval(context), v, self._drives)
        state.set_value(self._estimate, u)
        state.set_value(self._momentum, self._reflected * v)
        state.set_value(self._drive_torque, u)

    def _update_observer(self, context: Context, state: DiscreteValues) -> None:
        v = self._arm_state.Eval(context)[self._n :]
        p_previous = context.get_discrete_state(self._momentum).get_value()
        u_previous = context.get_discrete_state(self._drive_torque).get_value()
        estimate = context.get_discrete_state(self._estimate).get_value()
        p = self._reflected * v
        mean_load = u_previous - (p - p_previous) / self._h
        state.set_value(self._estimate, estimate + self._alpha * (mean_load - estimate))
        state.set_value(self._momentum, p)
        state.set_value(self._drive_torque,
                        drive_output_torque(self._command.Eval(context), v, self._drives))

    def _update_sensor(self, context: Context, state: DiscreteValues) -> None:
        step = round(context.get_time() / self._h)
        state.set_value(self._estimate, self._shaft.Eval(context) + self.sensor_noise(step))
