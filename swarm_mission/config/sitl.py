"""The ``[sitl]`` section: how sitl_stub simulates the autopilots (owned by sitl_stub).

Port layout (docs/sitl.md): vehicle with sysid ``s`` (1-based) listens for its autopilot link on
UDP ``base_port + port_step * (s - 1)`` and for its swarm-radio link on that port ``+ 1``; the
control interface is on ``base_port - 1`` and the ground endpoint's own socket on ``base_port - 2``.
"""

from __future__ import annotations

from dataclasses import dataclass


AUTOPILOTS = ("stub", "ardupilot")
GPS_NOISE_MODELS = ("wander", "white")  # sitl_stub/gps.py


@dataclass(frozen=True)
class SitlSection:
    base_port: int = 14600  # vehicle i's autopilot link listens on base_port + port_step * (i - 1)
    port_step: int = 10
    ground_url: str = "127.0.0.1:14550"  # the stub sends every vehicle's traffic here (SITL convention); "" = none
    speedup: float = 1.0
    gps_noise_m: float = 0.0  # horizontal GPS error, m: the wander's radius, or the white noise's σ
    gps_noise_model: str = "wander"  # "wander": ArduPilot SITL's SIM_GPS1_HNSE (a 12.6 s circle); "white": per-instant draws
    max_speed: float = 10.0  # initial WPNAV_SPEED, m/s (ArduCopter's default 1000 cm/s)
    max_accel: float = 2.5  # horizontal acceleration limit, m/s² (initial WPNAV_ACCEL)
    max_climb: float = 2.5  # climb/descent rate limit, m/s (initial WPNAV_SPEED_UP / _DN)
    home_spread_m: float = 3.0  # homes spread this far apart around the arena start
    signal_name: str = "SIGNAL"
    seed: int = 0
    # --- the stub's swarm: vehicles, homes, sensors, physics, battery ---
    vehicles: int = 0  # vehicles per stub process; 0 = mission.robots
    homes: tuple[tuple[float, float], ...] | None = None  # explicit homes (arena x, y); else derived from world.start(s)
    signal_rate_hz: float = 0.0  # NAMED_VALUE_FLOAT/INT sensor rate (sim Hz); 0 = mission.sensor_rate
    detector_name: str = "SRC_DET"  # NAMED_VALUE_INT: 1 while within world.detection_radius of the source
    default_stream_hz: float = 0.0  # telemetry rate on the autopilot links before anyone asks (Copter: 0)
    ground_stream_hz: float = 0.0  # same for the ground endpoint
    physics_hz: float = 50.0  # kinematic step rate in sim time
    disarm_delay_s: float = 10.0  # initial DISARM_DELAY: auto-disarm this long after landing (0: never)
    rtl_alt_m: float = 15.0  # initial RTL_ALT
    land_speed_m_s: float = 0.5  # initial LAND_SPEED
    battery_capacity_mah: float = 5200.0
    hover_current_a: float = 12.0  # battery drain while flying (idle current on the ground is 1.5 A)
    # --- lockstep (docs/sitl.md "Lockstep") ---
    lockstep: bool = True  # the sim clock stands still while any agent announces it is deciding
    lockstep_timeout_s: float = 5.0  # wall s without a DECIDING refresh: the agent is gone, its hold ends
    # --- firmware-like start-up and clocks (docs/sitl.md "Firmware vs stub") ---
    ekf_ready_s: float = 40.0  # autopilot s after boot until the EKF uses GPS and arming is allowed (real: ~41.6)
    boot_stagger_s: float = 0.8  # vehicle s booted (s-1)*this before the stub's t = 0: one boot clock each
    timesync_period_s: float = 10.0  # TIMESYNC requests on every link this often (autopilot s; 0: never)
    # --- the ArduPilot SITL backend of ``swarm-mission sim`` (docs/sitl.md "ArduPilot SITL backend") ---
    autopilot: str = "stub"  # "stub": sitl-stub; "ardupilot": N instances of ardupilot_bin + payload relays
    ardupilot_bin: str = ""  # the ArduCopter SITL binary (e.g. build/sitl/bin/arducopter)
    ardupilot_model: str = "quad"  # its --model
    # parameter files (comma-separated) read before the generated one; "": the binary tree's copter.parm, else
    # the model's frame generated into mission.parm (gcs/ardupilot_params.py)
    ardupilot_defaults: str = ""

    def _check(self):
        if not 1026 <= self.base_port <= 65000:
            yield "base_port", "must be in 1026..65000 (base_port - 2 is the ground socket)"
        if self.port_step < 2:
            yield "port_step", "must be >= 2 (each vehicle uses two ports)"
        if self.speedup <= 0:
            yield "speedup", "must be > 0"
        for name in ("gps_noise_m", "home_spread_m", "signal_rate_hz", "default_stream_hz", "ground_stream_hz",
                     "disarm_delay_s", "rtl_alt_m", "ekf_ready_s", "boot_stagger_s", "timesync_period_s"):
            if getattr(self, name) < 0:
                yield name, "must be >= 0"
        for name in ("max_speed", "max_accel", "max_climb", "physics_hz", "land_speed_m_s", "battery_capacity_mah"):
            if getattr(self, name) <= 0:
                yield name, "must be > 0"
        if not self.lockstep_timeout_s > 1.0:
            yield "lockstep_timeout_s", "must be > 1 (wall seconds; agents refresh a decision every second)"
        if self.vehicles < 0 or self.vehicles > 250:
            yield "vehicles", "must be in 0..250"
        if not 1 <= len(self.signal_name) <= 10:
            yield "signal_name", "must be 1..10 characters (NAMED_VALUE_FLOAT name)"
        if not 1 <= len(self.detector_name) <= 10:
            yield "detector_name", "must be 1..10 characters (NAMED_VALUE_INT name)"
        if self.gps_noise_model not in GPS_NOISE_MODELS:
            yield "gps_noise_model", f"must be one of {', '.join(GPS_NOISE_MODELS)}"
        if self.autopilot not in AUTOPILOTS:
            yield "autopilot", f"must be one of {', '.join(AUTOPILOTS)}"
        if self.ground_url and not _valid_hostport(self.ground_url):
            yield "ground_url", "must be HOST:PORT (e.g. 127.0.0.1:14550) or empty"


def _valid_hostport(text: str) -> bool:
    text = text.split("://", 1)[-1]
    host, _, port = text.rpartition(":")
    return bool(host) and port.isdigit() and 0 < int(port) < 65536
