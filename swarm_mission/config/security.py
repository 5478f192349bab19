"""The ``[security]`` section: MAVLink 2 signing of the swarm link (and optionally the autopilot link).

docs/security.md has the model. A key (``key_file`` or ``passphrase``) turns signing on for the
swarm link: every agent signs its TUNNEL frames and drops frames that are not signed with the
key (unless ``accept_unsigned``). ``sign_autopilot_link`` signs and verifies the agent ⇄ autopilot
link too; sitl_stub then behaves like ArduPilot with the key set: its vehicles sign their
autopilot links and drop unsigned or wrongly signed frames there (and on the ground endpoint,
unless ``sign_ground_link = false``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SecuritySection:
    key_file: str = ""  # 32 raw bytes or 64 hex digits; relative paths are relative to the working directory
    passphrase: str = ""  # or derive the key from a passphrase, as MAVProxy's `signing setup` does
    accept_unsigned: bool = False  # take unsigned frames even though a key is set (an explicit choice)
    sign_autopilot_link: bool = False  # also sign (and verify) the agent ⇄ autopilot link
    sign_ground_link: bool = True  # sitl_stub with sign_autopilot_link: sign/verify its ground endpoint too

    def _check(self):
        if self.key_file and self.passphrase:
            yield "key_file", "give key_file or passphrase, not both"
        if self.key_file and not Path(self.key_file).is_file():
            yield "key_file", f"no such file: {self.key_file}"
        elif self.key_file:
            from swarm_mission.protocol.signing import SigningKeyError, load_key

            try:
                load_key(self.key_file)
            except SigningKeyError as exc:
                yield "key_file", str(exc)
        if self.sign_autopilot_link and not self.enabled:
            yield "sign_autopilot_link", "needs a key (key_file or passphrase)"

    @property
    def enabled(self) -> bool:
        return bool(self.key_file or self.passphrase)

    def key(self) -> bytes | None:
        """The 32-byte secret key, or None when signing is off."""
        from swarm_mission.protocol.signing import key_from_passphrase, load_key

        if self.key_file:
            return load_key(self.key_file)
        if self.passphrase:
            return key_from_passphrase(self.passphrase)
        return None
