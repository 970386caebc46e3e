"""The MAVLink wire facts both sides need, written once and pure (no IO; imports neither
vehicle_sim nor gcs nor formation):

- ``signing``: MAVLink 2 message signing (the key, timestamps, the per-stream check); its names are
  re-exported here;
- ``framing``: pymavlink's frame bytes without its per-frame objects;
- ``fastdecode``: a MAVLink 2 frame decoded to pymavlink's message without its byte parser;
- ``header``: frame length, message id and sender read from the header bytes;
- ``px4mode``: PX4's custom_mode encoding (main mode in byte 2, sub mode in byte 3).
"""

from mavwire.signing import (
    ACCEPT_UNSIGNED,
    BAD_SIGNATURE,
    CMDLINE_WARNING,
    ENV_VAR,
    KEY_LEN,
    NEW_STREAM_MAX_BEHIND,
    REPLAY,
    SIGNATURE_BLOCK_LEN,
    TICKS_PER_S,
    UNIX_OFFSET_S,
    UNSIGNED,
    Signing,
    key_from_passphrase,
    loose_permissions,
    read_passphrase_file,
    wall_timestamp,
)

__all__ = ["ACCEPT_UNSIGNED", "BAD_SIGNATURE", "CMDLINE_WARNING", "ENV_VAR", "KEY_LEN", "NEW_STREAM_MAX_BEHIND",
           "REPLAY", "SIGNATURE_BLOCK_LEN", "TICKS_PER_S", "UNIX_OFFSET_S", "UNSIGNED", "Signing",
           "key_from_passphrase", "loose_permissions", "read_passphrase_file", "wall_timestamp"]
