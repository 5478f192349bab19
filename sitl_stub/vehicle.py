"""One simulated ArduCopter: kinematics, modes, arming, commands and parameters.

Pure data-in/data-out: sim time is an argument, nothing here touches sockets or clocks.
State is kept in the arena frame (x east, y north, z up, metres; the ground is z = 0).
What the vehicle wants to say on its own (an immediate HEARTBEAT after a mode or arm change,
STATUSTEXT) goes to ``outbox``, which the server drains.

ArduCopter behaviour followed (4.5 series): mode numbers and which modes allow arming;
takeoff only when armed and landed, in GUIDED (or in LOITER/ALT_HOLD/POSHOLD when param3 says
the pilot may navigate); disarm in the air refused unless forced (21196); GUIDED position
targets ignored outside GUIDED and while landed; velocity targets time out after GUID_TIMEOUT;
RTL climbs (RTL_ALT, cone slope, minimum climb), returns, loiters RTL_LOIT_TIME, lands and
disarms; LAND descends at LAND_SPEED below LAND_ALT_LOW and disarms on touchdown; any other
landed-and-armed state disarms after DISARM_DELAY.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.geo import ArenaFrame, GeoPoint

from .startup import PREARM_REPORT_PERIOD_S, StartUp

# ArduCopter mode numbers (custom_mode)
STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, CIRCLE, LAND = 0, 1, 2, 3, 4, 5, 6, 7, 9
DRIFT, SPORT, FLIP, AUTOTUNE, POSHOLD, BRAKE, THROW, SMART_RTL = 11, 13, 14, 15, 16, 17, 18, 21
MODE_NAMES = {STABILIZE: "STABILIZE", ACRO: "ACRO", ALT_HOLD: "ALT_HOLD", AUTO: "AUTO", GUIDED: "GUIDED",
              LOITER: "LOITER", RTL: "RTL", CIRCLE: "CIRCLE", LAND: "LAND", DRIFT: "DRIFT", SPORT: "SPORT",
              FLIP: "FLIP", AUTOTUNE: "AUTOTUNE", POSHOLD: "POSHOLD", BRAKE: "BRAKE", THROW: "THROW",
              SMART_RTL: "SMART_RTL"}
# Modes simulated here. Without RC input STABILIZE/ALT_HOLD/POSHOLD hold position like LOITER.
SUPPORTED_MODES = {STABILIZE, ALT_HOLD, GUIDED, LOITER, RTL, LAND, POSHOLD, BRAKE}
ARMABLE_MODES = {STABILIZE, ACRO, ALT_HOLD, GUIDED, LOITER, DRIFT, SPORT, POSHOLD}
GUIDED_FLAG_MODES = {AUTO, RTL, LOITER, GUIDED, CIRCLE, POSHOLD, BRAKE, SMART_RTL}
PILOT_TAKEOFF_MODES = {ALT_HOLD, LOITER, POSHOLD, SPORT}

FORCE_ARM = 2989.0
FORCE_DISARM = 21196.0
RTL_ABS_MIN_CLIMB = 2.5  # m, ArduCopter's RTL_ABS_MIN_CLIMB
GRAVITY = 9.80665
FRAME_REFUSAL = "Motors: Check frame class and type"  # ArduCopter's motors check with FRAME_CLASS 0
LAND_DISARM_DELAY_S = 0.9  # ArduCopter 4.7 SITL: ON_GROUND is reported ~0.9 s before "Disarming motors"
# ArduPilot 4.7 renamed the system id parameters; the old names still read and set them
PARAM_ALIASES = {"SYSID_THISMAV": "MAV_SYSID", "SYSID_MYGCS": "MAV_GCS_SYSID"}

R = mav  # MAV_RESULT_*, MAV_FRAME_*, ... constants

_GLOBAL_FRAMES = {mav.MAV_FRAME_GLOBAL: "amsl", mav.MAV_FRAME_GLOBAL_INT: "amsl",
                  mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: "rel", mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "rel",
                  mav.MAV_FRAME_GLOBAL_TERRAIN_ALT: "rel", mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "rel"}
_LOCAL_FRAMES = {mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED, mav.MAV_FRAME_BODY_NED,
                 mav.MAV_FRAME_BODY_OFFSET_NED}
POS_IGNORE = 0b111
VEL_IGNORE = 0b111000
ACC_IGNORE = 0b111000000
YAW_IGNORE = 1024

_I8, _I16, _I32, _F = (mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_INT16, mav.MAV_PARAM_TYPE_INT32,
                       mav.MAV_PARAM_TYPE_REAL32)


def default_params(sysid: int, sitl) -> dict[str, list]:
    """The parameter subset, name -> [value, MAV_PARAM_TYPE], with ArduCopter's units and defaults."""
    return {
        "MAV_SYSID": [float(sysid), _I16], "MAV_GCS_SYSID": [255.0, _I16],
        "FRAME_CLASS": [1.0, _I8], "FRAME_TYPE": [1.0, _I8],
        "ARMING_CHECK": [1.0, _I32], "DISARM_DELAY": [float(round(sitl.disarm_delay_s)), _I8],
        "WPNAV_SPEED": [sitl.max_speed * 100.0, _F], "WPNAV_SPEED_UP": [sitl.max_climb * 100.0, _F],
        "WPNAV_SPEED_DN": [min(150.0, sitl.max_climb * 100.0), _F], "WPNAV_ACCEL": [sitl.max_accel * 100.0, _F],
        "WPNAV_RADIUS": [200.0, _F], "WPNAV_JERK": [1.0, _F], "WP_YAW_BEHAVIOR": [2.0, _I8],
        "RTL_ALT": [round(sitl.rtl_alt_m * 100.0), _I32], "RTL_ALT_FINAL": [0.0, _I16],
        "RTL_CLIMB_MIN": [0.0, _I16], "RTL_SPEED": [0.0, _I16], "RTL_LOIT_TIME": [5000.0, _I32],
        "RTL_CONE_SLOPE": [3.0, _F],
        "LAND_SPEED": [round(sitl.land_speed_m_s * 100.0), _I16], "LAND_SPEED_HIGH": [0.0, _I16],
        "LAND_ALT_LOW": [1000.0, _I16], "PILOT_TKOFF_ALT": [0.0, _F], "PILOT_SPEED_UP": [250.0, _I16],
        "GUID_TIMEOUT": [3.0, _F], "ANGLE_MAX": [3000.0, _I16], "FS_GCS_ENABLE": [0.0, _I8],
        "BATT_MONITOR": [4.0, _I8], "BATT_CAPACITY": [float(round(sitl.battery_capacity_mah)), _I32],
        "BATT_LOW_VOLT": [14.0, _F], "SIM_SPEEDUP": [float(sitl.speedup), _F],
    }


class Vehicle:
    def __init__(self, sysid: int, home_xy: tuple[float, float], frame: ArenaFrame, sitl, t0: float = 0.0,
                 boot_offset_s: float = 0.0):
        self.sysid = sysid
        # its own boot clock: booted boot_offset_s before the stub's t = 0 (uptime = t + offset)
        self.boot_offset_s = float(boot_offset_s)
        self.startup = StartUp(getattr(sitl, "ekf_ready_s", 0.0))
        self.next_prearm_report = self.startup.ready_s
        self.frame = frame
        self.sitl = sitl
        self.home = (float(home_xy[0]), float(home_xy[1]), 0.0)  # arena; also the EKF origin
        self.home_geo: GeoPoint = frame.arena_to_geo(*self.home)
        self.params = default_params(sysid, sitl)
        self.pos = list(self.home)
        self.vel = [0.0, 0.0, 0.0]
        self.acc = [0.0, 0.0, 0.0]
        self.yaw = 0.0  # rad, from north, clockwise
        self.armed = False
        self.mode = STABILIZE
        self.land_complete = True
        self.dead = False
        self.t = t0
        self.landed_since = t0
        self.armed_since = t0
        self.outbox: list[tuple] = []
        # guided state
        self.submode = "hold"  # hold | takeoff | pos | vel | posvel
        self.target = list(self.home)
        self.target_vel = (0.0, 0.0, 0.0)
        self.target_time = t0
        self.target_yaw: float | None = None
        # ArduCopter's GUIDED speed: WPNAV_SPEED as it was when GUIDED was entered, unless a
        # DO_CHANGE_SPEED came after the session's first position target (which re-inits wpnav)
        self.guided_default = self.p("WPNAV_SPEED") / 100.0
        self.guided_speed: float | None = None  # DO_CHANGE_SPEED / DO_REPOSITION speed, m/s
        self.disarm_at: float | None = None  # LAND/RTL touchdown: the disarm follows ON_GROUND
        # RTL / LAND state
        self.rtl_stage = ""
        self.rtl_alt = 0.0
        self.rtl_loiter_until = 0.0
        # battery
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.trace: list[tuple[float, float, float]] = [(t0, self.pos[0], self.pos[1])]

    # ------------------------------------------------------------------ params
    def p(self, name: str) -> float:
        return self.params[name][0]

    @staticmethod
    def param_name(name: str) -> str:
        """The parameter's 4.7 name (SYSID_THISMAV -> MAV_SYSID, SYSID_MYGCS -> MAV_GCS_SYSID)."""
        return PARAM_ALIASES.get(name, name)

    def param_set(self, name: str, value: float) -> bool:
        name = self.param_name(name)
        if name not in self.params or not math.isfinite(value):
            return False
        if name in ("MAV_SYSID", "SIM_SPEEDUP"):
            return True  # ArduPilot applies MAV_SYSID after a reboot; echo the current value
        ptype = self.params[name][1]
        self.params[name][0] = float(round(value)) if ptype != _F else float(value)
        return True

    # ---------------------------------------------------------------- derived
    @property
    def landed_state(self) -> int:
        if self.land_complete:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.submode == "takeoff" and self.mode == GUIDED:
            return mav.MAV_LANDED_STATE_TAKEOFF
        if self.mode == LAND or (self.mode == RTL and self.rtl_stage == "land"):
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_IN_AIR

    @property
    def base_mode(self) -> int:
        b = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED | \
            mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in GUIDED_FLAG_MODES:
            b |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            b |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def uptime(self, now: float | None = None) -> float:
        """Seconds since this autopilot booted (its time_boot_ms / 1000)."""
        return (self.t if now is None else now) + self.boot_offset_s

    @property
    def system_status(self) -> int:
        """BOOT until "ArduPilot Ready", STANDBY on the ground (armed or not), ACTIVE flying (4.7 SITL)."""
        if self.dead:
            return mav.MAV_STATE_EMERGENCY
        if not self.startup.booted(self.uptime()):
            return mav.MAV_STATE_BOOT
        return mav.MAV_STATE_ACTIVE if self.armed and not self.land_complete else mav.MAV_STATE_STANDBY

    def rel_alt(self) -> float:
        return self.pos[2] - self.home[2]

    def geo(self, pos=None) -> GeoPoint:
        return self.frame.arena_to_geo(*(self.pos if pos is None else pos))

    def ned(self, pos=None) -> tuple[float, float, float]:
        """NED relative to the EKF origin (= home)."""
        return self.frame.arena_to_ned(self.home_geo, *(self.pos if pos is None else pos))

    def _say(self, severity: int, text: str) -> None:
        self.outbox.append(("statustext", severity, text))

    def _changed(self) -> None:
        self.outbox.append(("heartbeat",))

    # ------------------------------------------------------------------ modes
    def set_mode(self, mode: int, now: float) -> bool:
        if self.dead:
            return False
        if mode not in SUPPORTED_MODES:
            self._say(mav.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return False
        if mode == self.mode:
            return True
        self.mode = mode
        here = list(self.pos)
        if mode == GUIDED:  # a new GUIDED session: the speed is WPNAV_SPEED as it is now
            self.submode, self.target, self.target_yaw, self.guided_speed = "hold", self._stopping_point(), None, None
            self.guided_default = self.p("WPNAV_SPEED") / 100.0
        elif mode in (LOITER, STABILIZE, ALT_HOLD, POSHOLD, BRAKE):
            self.submode, self.target = "hold", (here if mode == BRAKE else self._stopping_point())
        elif mode == LAND:
            self.submode, self.target = "hold", self._stopping_point()
        elif mode == RTL:
            self._rtl_start(now)
        self._changed()
        return True

    def _stopping_point(self) -> list[float]:
        """Where the vehicle stops from its current velocity at the acceleration limit."""
        a = max(self.p("WPNAV_ACCEL") / 100.0, 1e-3)
        sp = math.hypot(self.vel[0], self.vel[1])
        out = list(self.pos)
        if sp > 1e-6:
            d = sp * sp / (2.0 * a)
            out[0] += self.vel[0] / sp * d
            out[1] += self.vel[1] / sp * d
        return out

    def _rtl_start(self, now: float) -> None:
        cur = self.rel_alt()
        rtl_alt = self.p("RTL_ALT") / 100.0
        target = max(rtl_alt, cur)
        slope = self.p("RTL_CONE_SLOPE")
        if slope >= 0.5:
            dist = math.hypot(self.pos[0] - self.home[0], self.pos[1] - self.home[1])
            target = max(cur, min(target, max(dist * slope, cur + RTL_ABS_MIN_CLIMB)))
        target = max(target, cur + self.p("RTL_CLIMB_MIN") / 100.0)
        self.rtl_alt = target
        self.rtl_stage = "climb"
        self.target = [self.pos[0], self.pos[1], self.home[2] + target]

    # ----------------------------------------------------------------- arming
    def arm(self, force: bool, now: float, denied: bool = False) -> int:
        if self.dead:
            return mav.MAV_RESULT_FAILED
        if self.armed:
            return mav.MAV_RESULT_ACCEPTED
        frame = self.frame_refusal()
        if frame is not None:  # a must-run check: no motors to spin, forced or not
            self._say(mav.MAV_SEVERITY_CRITICAL, "Arm: " + frame)
            return mav.MAV_RESULT_FAILED
        if not force:
            refusal = self.startup.arm_refusal(self.uptime(now))
            if refusal is not None:  # the firmware's pre-arm checks until its EKF uses GPS
                self._say(mav.MAV_SEVERITY_CRITICAL, refusal)
                return mav.MAV_RESULT_FAILED
            if denied:
                self._say(mav.MAV_SEVERITY_CRITICAL, "PreArm: Fault injected (deny_arm)")
                return mav.MAV_RESULT_FAILED
            if self.mode not in ARMABLE_MODES:
                self._say(mav.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
                return mav.MAV_RESULT_FAILED
            if self.consumed_mah >= self.p("BATT_CAPACITY") * 0.95:
                self._say(mav.MAV_SEVERITY_CRITICAL, "PreArm: Battery below minimum arming capacity")
                return mav.MAV_RESULT_FAILED
        self.armed = True
        self.armed_since = now
        self.landed_since = now
        if self.mode in (GUIDED, LOITER, STABILIZE, ALT_HOLD, POSHOLD, BRAKE):
            self.submode, self.target = "hold", list(self.pos)
        self._changed()
        return mav.MAV_RESULT_ACCEPTED

    def frame_refusal(self) -> str | None:
        """ArduCopter's motors check: with FRAME_CLASS 0 (undefined: the SITL binary's own default,
        before a defaults file sets it) the motors never initialise and every ARM is refused."""
        return FRAME_REFUSAL if self.p("FRAME_CLASS") == 0 else None

    def disarm(self, force: bool, now: float, reason: str = "") -> int:
        if not self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if not force and not self.land_complete:
            self._say(mav.MAV_SEVERITY_CRITICAL, "Disarm: vehicle is flying (force with param2=21196)")
            return mav.MAV_RESULT_FAILED
        self.armed = False
        self.disarm_at = None
        if reason:
            self._say(mav.MAV_SEVERITY_INFO, reason)
        self._changed()
        return mav.MAV_RESULT_ACCEPTED

    def kill(self) -> None:
        """Fault: the vehicle dies where it is and falls to the ground."""
        self.dead = True
        self.armed = False
        self.pos[2] = self.home[2]
        self.vel = [0.0, 0.0, 0.0]
        self.land_complete = True

    # --------------------------------------------------------------- commands
    def command(self, cmd: int, p: tuple, now: float, *, is_int: bool = False, frame: int | None = None,
                arm_denied: bool = False) -> int:
        """Act on COMMAND_LONG/COMMAND_INT ``cmd`` with params ``p`` (7 values; for COMMAND_INT
        p[4], p[5] are x, y as degE7 ints and ``frame`` is its frame). Returns MAV_RESULT."""
        if self.dead:
            return mav.MAV_RESULT_FAILED
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                return self.arm(p[1] == FORCE_ARM, now, arm_denied)
            if p[0] == 0.0:
                return self.disarm(p[1] == FORCE_DISARM, now)
            return mav.MAV_RESULT_DENIED
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            return self.handle_set_mode(int(p[0]), int(p[1]), now)
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return self.takeoff(p[6], must_navigate=(p[2] == 0.0), now=now)
        if cmd == mav.MAV_CMD_NAV_LAND:
            return mav.MAV_RESULT_ACCEPTED if self.set_mode(LAND, now) else mav.MAV_RESULT_FAILED
        if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return mav.MAV_RESULT_ACCEPTED if self.set_mode(RTL, now) else mav.MAV_RESULT_FAILED
        if cmd == mav.MAV_CMD_DO_REPOSITION:
            return self.reposition(p, now, is_int, frame)
        if cmd == mav.MAV_CMD_DO_CHANGE_SPEED:
            return self.change_speed(p[0], p[1])
        return mav.MAV_RESULT_UNSUPPORTED

    def change_speed(self, speed_type: float, speed: float) -> int:
        """MAV_CMD_DO_CHANGE_SPEED: types 0 (air) and 1 (ground) set the horizontal speed at once;
        a GUIDED session's first position target re-inits it (wpnav), so one sent before that is lost;
        -1 (and types 2, 3: climb/descent, not simulated) accepted without change."""
        if not (math.isfinite(speed_type) and math.isfinite(speed)):
            return mav.MAV_RESULT_DENIED
        if speed == -1.0 or int(speed_type) in (2, 3):
            return mav.MAV_RESULT_ACCEPTED
        if speed <= 0 or int(speed_type) not in (0, 1):
            return mav.MAV_RESULT_DENIED
        self.guided_speed = float(speed)
        return mav.MAV_RESULT_ACCEPTED

    def _position_control_start(self) -> None:
        """A GUIDED position target after takeoff, hold or velocity control: ArduCopter's
        pos_control_start re-inits wpnav at the session's default speed (a DO_CHANGE_SPEED sent
        earlier does not take)."""
        if self.submode not in ("pos", "posvel"):
            self.guided_speed = None

    def handle_set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        if not base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mav.MAV_RESULT_UNSUPPORTED  # ArduPilot only understands custom modes
        return mav.MAV_RESULT_ACCEPTED if self.set_mode(custom_mode, now) else mav.MAV_RESULT_FAILED

    def takeoff(self, alt_m: float, must_navigate: bool, now: float) -> int:
        if not self.armed or not self.land_complete:
            return mav.MAV_RESULT_FAILED
        if self.mode != GUIDED and (must_navigate or self.mode not in PILOT_TAKEOFF_MODES):
            return mav.MAV_RESULT_FAILED
        if not math.isfinite(alt_m):
            return mav.MAV_RESULT_DENIED
        alt = max(alt_m, 0.0)
        if alt <= 0.0:
            alt = max(self.p("PILOT_TKOFF_ALT") / 100.0, 1.0)
        self.land_complete = False
        self.submode = "takeoff"
        self.target = [self.pos[0], self.pos[1], self.home[2] + alt]
        return mav.MAV_RESULT_ACCEPTED

    def reposition(self, p: tuple, now: float, is_int: bool, frame: int | None) -> int:
        change_mode = int(p[1]) & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE if math.isfinite(p[1]) else 0
        if is_int:
            lat, lon = p[4] * 1e-7, p[5] * 1e-7
            kind = _GLOBAL_FRAMES.get(frame if frame is not None else -1)
            if kind is None:
                return mav.MAV_RESULT_DENIED
        else:
            lat, lon, kind = p[4], p[5], "rel"  # ArduPilot treats COMMAND_LONG locations as relative-alt
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            return mav.MAV_RESULT_DENIED
        if self.mode != GUIDED:
            if not change_mode:
                return mav.MAV_RESULT_DENIED
            if not self.set_mode(GUIDED, now):
                return mav.MAV_RESULT_FAILED
        alt = p[6]
        if not math.isfinite(alt):
            alt_amsl = self.geo().alt
        else:
            alt_amsl = alt if kind == "amsl" else self.home_geo.alt + alt
        target = self.frame.geo_to_arena(GeoPoint(lat, lon, alt_amsl))
        self._guided_goto(list(target), now)
        if p[0] > 0 and math.isfinite(p[0]):
            self.guided_speed = float(p[0])
        return mav.MAV_RESULT_ACCEPTED

    def _guided_goto(self, target: list[float], now: float) -> None:
        target[2] = max(target[2], self.home[2])
        self._position_control_start()
        self.target = target
        self.submode = "pos"
        self.target_time = now
        if self.land_complete:
            self.submode = "hold"  # landed: ArduCopter keeps it on the ground until a takeoff
            self.target = list(self.pos)

    # ------------------------------------------------- SET_POSITION_TARGET_*
    def set_position_target_global(self, frame: int, type_mask: int, lat_int: int, lon_int: int, alt: float,
                                   vx: float, vy: float, vz: float, yaw: float, now: float) -> bool:
        if self.dead or self.mode != GUIDED:
            return False
        kind = _GLOBAL_FRAMES.get(frame)
        if kind is None:
            return False
        pos_ignore = bool(type_mask & POS_IGNORE)
        target = None
        if not pos_ignore:
            lat, lon = lat_int * 1e-7, lon_int * 1e-7
            if not (-90 <= lat <= 90 and -180 <= lon <= 180) or not math.isfinite(alt):
                return False
            alt_amsl = alt if kind == "amsl" else self.home_geo.alt + alt
            target = list(self.frame.geo_to_arena(GeoPoint(lat, lon, alt_amsl)))
        return self._apply_target(target, type_mask, (vy, vx, -vz), yaw, now)  # NED vel -> ENU

    def set_position_target_local(self, frame: int, type_mask: int, x: float, y: float, z: float,
                                  vx: float, vy: float, vz: float, yaw: float, now: float) -> bool:
        if self.dead or self.mode != GUIDED or frame not in _LOCAL_FRAMES:
            return False
        pos_ignore = bool(type_mask & POS_IGNORE)
        n, e, d = x, y, z
        vn, ve, vd = vx, vy, vz
        if frame in (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED):
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            vn, ve = vx * c - vy * s, vx * s + vy * c
            if frame == mav.MAV_FRAME_BODY_OFFSET_NED:
                n, e = x * c - y * s, x * s + y * c
        target = None
        if not pos_ignore:
            if not all(math.isfinite(v) for v in (n, e, d)):
                return False
            if frame == mav.MAV_FRAME_LOCAL_NED or frame == mav.MAV_FRAME_BODY_NED:
                # BODY_NED positions are relative to the EKF origin (ArduCopter), like LOCAL_NED
                target = list(self.frame.ned_to_arena(self.home_geo, n, e, d))
            else:  # offsets from the current position
                target = [self.pos[0] + e, self.pos[1] + n, self.pos[2] - d]
        return self._apply_target(target, type_mask, (ve, vn, -vd), yaw, now)

    def _apply_target(self, target, type_mask, vel_enu, yaw, now) -> bool:
        vel_ignore = bool(type_mask & VEL_IGNORE)
        if not (type_mask & YAW_IGNORE) and math.isfinite(yaw):
            self.target_yaw = yaw
        if target is not None and self.land_complete:
            return True  # accepted, but a landed copter stays on the ground
        if target is not None:
            target[2] = max(target[2], self.home[2])
            self._position_control_start()
            self.target = target
            self.submode = "pos" if vel_ignore else "posvel"
            self.target_vel = (0.0, 0.0, 0.0) if vel_ignore else vel_enu
        elif not vel_ignore:
            if not all(math.isfinite(v) for v in vel_enu):
                return False
            self.submode = "vel"
            self.target_vel = vel_enu
        else:  # nothing usable: ArduCopter stops (guided init)
            self.submode, self.target = "hold", self._stopping_point()
        self.target_time = now
        return True

    # ---------------------------------------------------------------- physics
    def step(self, t: float, max_dt: float = 0.1) -> None:
        """Advance the simulation to sim time ``t``. ``trace`` holds (t, x, y) of the start and of every
        sub-step's end, so a sensor can test the path flown in between (the source detector)."""
        self.trace = [(self.t, self.pos[0], self.pos[1])]
        self._start_up(self.uptime(), self.uptime(t))
        while self.t < t - 1e-12:
            dt = min(max_dt, t - self.t)
            self._step(dt)
            self.t += dt
            self.trace.append((self.t, self.pos[0], self.pos[1]))

    def _start_up(self, before: float, after: float) -> None:
        """The boot's messages as their moments pass; a mode set before "ArduPilot Ready" reverts."""
        if self.dead:
            return
        su = self.startup
        if before < su.ready_s <= after and self.mode != STABILIZE:
            self.mode = STABILIZE
            self._changed()
        for text in su.texts_between(before, after):
            self._say(mav.MAV_SEVERITY_INFO, text)
        if not self.armed and su.booted(after) and after >= self.next_prearm_report:
            self.next_prearm_report = after + PREARM_REPORT_PERIOD_S
            refusal = self.frame_refusal() or su.arm_refusal(after)
            if refusal is not None:  # ArduPilot repeats the failing pre-arm check to the GCS
                self._say(mav.MAV_SEVERITY_CRITICAL, "PreArm: " + refusal.removeprefix("Arm: "))

    def _limits(self) -> tuple[float, float, float, float]:
        v_h = self.p("WPNAV_SPEED") / 100.0
        if self.mode == GUIDED:
            v_h = self.guided_speed or self.guided_default
        if self.mode == RTL and self.p("RTL_SPEED") > 0:
            v_h = self.p("RTL_SPEED") / 100.0
        v_h = min(v_h, self.sitl.max_speed * 4.0)
        v_up = self.p("WPNAV_SPEED_UP") / 100.0
        v_dn = self.p("WPNAV_SPEED_DN") / 100.0
        accel = max(self.p("WPNAV_ACCEL") / 100.0, 0.05)
        return max(v_h, 0.01), max(v_up, 0.05), max(v_dn, 0.05), accel

    def _jerk(self) -> float:
        return max(self.p("WPNAV_JERK"), 0.1)

    def _step(self, dt: float) -> None:
        now = self.t + dt
        self._battery(dt)
        if self.dead:
            return
        if not self.armed:
            self._fall(dt)
            return
        v_h, v_up, v_dn, accel = self._limits()
        if self.land_complete:
            self.vel = [0.0, 0.0, 0.0]
            self.acc = [0.0, 0.0, 0.0]
            if self.disarm_at is not None and now >= self.disarm_at:
                self.disarm(force=True, now=now, reason="Disarming motors")
                return
            self._auto_disarm(now)
            return
        mode = self.mode
        vel_ff = (0.0, 0.0, 0.0)
        target = self.target
        if mode == GUIDED:
            if self.submode in ("vel", "posvel") and now - self.target_time > self.p("GUID_TIMEOUT"):
                self.submode, self.target = "hold", self._stopping_point()  # stale velocity command
                target = self.target
            if self.submode == "vel":
                self._track_velocity(self.target_vel, v_h, v_up, v_dn, accel, dt)
                return
            if self.submode == "posvel":
                vel_ff = self.target_vel
                tx = self.target
                age = now - self.target_time
                target = [tx[0] + vel_ff[0] * age, tx[1] + vel_ff[1] * age, tx[2] + vel_ff[2] * age]
            if self.submode == "takeoff" and abs(self.pos[2] - self.target[2]) < 0.05:
                self.submode = "hold"
        elif mode == LAND:
            self._descend(dt, v_h, accel)
            return
        elif mode == RTL:
            if self._rtl(now, dt, v_h, v_up, v_dn, accel):
                return
            target = self.target
        self._track_position(target, vel_ff, v_h, v_up, v_dn, accel, dt)

    def _rtl(self, now, dt, v_h, v_up, v_dn, accel) -> bool:
        """RTL stages; returns True when the stage moved the vehicle itself."""
        home_z = self.home[2] + self.rtl_alt
        if self.rtl_stage == "climb":
            self.target = [self.target[0], self.target[1], home_z]
            if self.pos[2] >= home_z - 0.05:
                self.rtl_stage = "return"
        if self.rtl_stage == "return":
            self.target = [self.home[0], self.home[1], home_z]
            if math.hypot(self.pos[0] - self.home[0], self.pos[1] - self.home[1]) < 0.05 and \
                    math.hypot(self.vel[0], self.vel[1]) < 0.1:
                self.rtl_stage = "loiter"
                self.rtl_loiter_until = now + self.p("RTL_LOIT_TIME") / 1000.0
        if self.rtl_stage == "loiter" and now >= self.rtl_loiter_until:
            final = self.p("RTL_ALT_FINAL") / 100.0
            if final > 0:
                self.rtl_stage = "final"
                self.target = [self.home[0], self.home[1], self.home[2] + final]
            else:
                self.rtl_stage = "land"
                self.target = [self.home[0], self.home[1], self.pos[2]]
        if self.rtl_stage == "land":
            self._descend(dt, v_h, accel)
            return True
        return False

    def _descend(self, dt: float, v_h: float, accel: float) -> None:
        """LAND: hold horizontally, descend at LAND_SPEED_HIGH/WPNAV_SPEED_DN, LAND_SPEED below LAND_ALT_LOW."""
        high = self.p("LAND_SPEED_HIGH") / 100.0 or self.p("WPNAV_SPEED_DN") / 100.0
        low = self.p("LAND_SPEED") / 100.0
        rate = low if self.rel_alt() <= self.p("LAND_ALT_LOW") / 100.0 else max(high, low)
        ground = self.home[2]
        tgt = [self.target[0], self.target[1], ground - 1.0]
        self._track_position(tgt, (0.0, 0.0, 0.0), v_h, 0.5, max(rate, 0.05), accel, dt)
        if self.pos[2] <= ground:
            self._touchdown(reason="Land complete")

    def _touchdown(self, reason: str) -> None:
        descent = -self.vel[2]
        self.pos[2] = self.home[2]
        self.vel = [0.0, 0.0, 0.0]
        if not self.land_complete:
            self.land_complete = True
            self.landed_since = self.t
            self._say(mav.MAV_SEVERITY_INFO, f"SIM Hit ground at {max(descent, 0.0):.1f} m/s")
            if self.mode == LAND or (self.mode == RTL and self.rtl_stage == "land"):
                # the firmware reports ON_GROUND first and disarms ~0.9 s later
                self.disarm_at = self.t + LAND_DISARM_DELAY_S

    def _auto_disarm(self, now: float) -> None:
        delay = self.p("DISARM_DELAY")
        if delay > 0 and now - self.landed_since >= delay:
            self.disarm(force=True, now=now, reason="Auto disarmed")

    def _fall(self, dt: float) -> None:
        if self.pos[2] > self.home[2]:
            self.vel = [0.0, 0.0, self.vel[2] - GRAVITY * dt]
            self.pos[2] = max(self.home[2], self.pos[2] + self.vel[2] * dt)
        if self.pos[2] <= self.home[2]:
            self.pos[2] = self.home[2]
            self.vel = [0.0, 0.0, 0.0]
            if not self.land_complete:
                self.land_complete = True
                self.landed_since = self.t

    def _track_velocity(self, v_enu, v_h, v_up, v_dn, accel, dt) -> None:
        vx, vy = v_enu[0], v_enu[1]
        sp = math.hypot(vx, vy)
        if sp > v_h:
            vx, vy = vx / sp * v_h, vy / sp * v_h
        vz = min(max(v_enu[2], -v_dn), v_up)
        self._integrate((vx, vy, vz), accel, dt)

    def _track_position(self, target, vel_ff, v_h, v_up, v_dn, accel, dt) -> None:
        ex, ey, ez = target[0] - self.pos[0], target[1] - self.pos[1], target[2] - self.pos[2]
        dist = math.hypot(ex, ey)
        if dist > 1e-9:
            if any(vel_ff[:2]):  # a moving target: the position controller on the tracking error
                s = min(_sqrt_controller(dist, accel), v_h, dist / dt)
            else:  # a fixed destination: wpnav's trajectory, braking only as late as accel and jerk allow
                s = min(_stopping_speed(dist, accel, self._jerk()), v_h, dist / dt)
            vx, vy = ex / dist * s + vel_ff[0], ey / dist * s + vel_ff[1]
        else:
            vx, vy = vel_ff[0], vel_ff[1]
        sp = math.hypot(vx, vy)
        if sp > v_h:
            vx, vy = vx / sp * v_h, vy / sp * v_h
        vz = math.copysign(min(_sqrt_controller(abs(ez), accel), abs(ez) / dt), ez) + vel_ff[2]
        vz = min(max(vz, -v_dn), v_up)
        self._integrate((vx, vy, vz), accel, dt)
        if dist < 1e-3 and math.hypot(self.vel[0], self.vel[1]) < accel * dt and not any(vel_ff):
            self.pos[0], self.pos[1] = target[0], target[1]
            self.vel[0] = self.vel[1] = 0.0
        if abs(ez) < 1e-3 and abs(self.vel[2]) < accel * dt and not vel_ff[2]:
            self.pos[2] = max(target[2], self.home[2])
            self.vel[2] = 0.0

    def _integrate(self, v_des, accel, dt) -> None:
        dvx, dvy = v_des[0] - self.vel[0], v_des[1] - self.vel[1]
        dvh = math.hypot(dvx, dvy)
        lim = accel * dt
        if dvh > lim:
            dvx, dvy = dvx / dvh * lim, dvy / dvh * lim
        dvz = min(max(v_des[2] - self.vel[2], -lim), lim)
        self.acc = [dvx / dt, dvy / dt, dvz / dt]
        old = self.vel
        self.vel = [old[0] + dvx, old[1] + dvy, old[2] + dvz]
        for i in range(3):
            self.pos[i] += 0.5 * (old[i] + self.vel[i]) * dt
        if self.pos[2] < self.home[2]:
            self.pos[2] = self.home[2]
            self.vel[2] = max(self.vel[2], 0.0)
        sp = math.hypot(self.vel[0], self.vel[1])
        if self.target_yaw is not None and self.mode == GUIDED:
            self.yaw = self.target_yaw
        elif sp > 0.3:
            self.yaw = math.atan2(self.vel[0], self.vel[1])  # face the direction of travel

    def _battery(self, dt: float) -> None:
        if self.dead:
            self.current_a = 0.0
        elif self.armed and not self.land_complete:
            self.current_a = self.sitl.hover_current_a
        else:
            self.current_a = 3.0 if self.armed else 1.5
        self.consumed_mah += self.current_a * dt / 3.6

    def battery_remaining(self) -> float:
        cap = self.p("BATT_CAPACITY") or self.sitl.battery_capacity_mah
        return max(0.0, 1.0 - self.consumed_mah / cap)

    def battery_voltage(self) -> float:
        return 4 * (3.5 + 0.7 * self.battery_remaining()) - 0.01 * self.current_a  # 4S LiPo


def _stopping_speed(distance: float, accel: float, jerk: float) -> float:
    """The highest speed from which a jerk- and acceleration-limited stop (ArduCopter's S-curve
    braking: deceleration ramped at ``jerk`` up to ``accel`` and back) ends within ``distance``.

    Unsaturated (v <= a²/j): the stop takes 2·sqrt(v/j) over v^1.5/sqrt(j), so v = (j·d²)^(1/3);
    saturated: d = v²/(2a) + v·a/(2j). Flying at ``min(V, this)`` toward a fixed point brakes as late as
    the limits allow (the old pure sqrt controller with P = 1 started slowing 2.5 m out at V = 5 m/s and
    crept the last centimetres exponentially: a 0.5 m leg at 0.1 m/s took 5.4 s instead of ~5.0 s)."""
    if distance <= 0.0:
        return 0.0
    if distance <= accel ** 3 / jerk ** 2:
        return (jerk * distance * distance) ** (1.0 / 3.0)
    b = accel * accel / jerk
    return 0.5 * (-b + math.sqrt(b * b + 8.0 * accel * distance))


def _sqrt_controller(error: float, accel: float, k: float = 1.0) -> float:
    """ArduPilot's sqrt controller: linear near the target, braking at ``accel`` further out."""
    linear = accel / (k * k)
    if error <= linear:
        return k * error
    return math.sqrt(2.0 * accel * (error - linear / 2.0))
