"""A deployment's Zenoh configuration file (JSON5), checked and merged over relaymap's own settings.

Three layers make a process's configuration, each over the one before: relaymap's defaults (mode,
scouting off, the default endpoint), the file, then what the command line and relaymap set explicitly
(an endpoint flag, TLS certificates, credentials, the router's access control). Objects merge key by
key; any other value, lists included, replaces the one below. Some keys are relaymap's alone: a file
that sets one is refused, since it would undo the run's security or its radio isolation.
"""
from __future__ import annotations

import json
from pathlib import Path

# Big enough for zenoh's fully commented DEFAULT_CONFIG.json5 (about 40 KiB) several times over; the
# pure-Python json5 parser takes about 5 s for this much, so the bound also bounds the start-up delay.
MAX_FILE_BYTES = 256 * 1024

_DISCOVERY = ("discovery would let processes find and reach each other around the world's simulated radio "
              "(relaymap sets every endpoint explicitly)")
# key path -> why relaymap keeps it
RELAYMAP_OWNS = {
    "mode": "relaymap sets each process's mode (the world hosts the router, every other process is a client)",
    "access_control": "the router's access control is relaymap's: each role's rights (docs/security.md)",
    "transport/auth": "authentication is relaymap's: --credentials and --users",
    "scouting/multicast": _DISCOVERY,
    "scouting/gossip": _DISCOVERY,
    "adminspace": "the admin space would let a connected process read the router's configuration, "
                  "credentials included, or change it",
    "plugins": "a plugin (such as the REST interface) would serve the run's keys outside its access control",
    "plugins_loading": "a plugin (such as the REST interface) would serve the run's keys outside its access "
                       "control",
}


class ZenohConfigError(ValueError):
    """A configuration that cannot be used; the message says why (the caller names the file)."""


def refuse_owned(settings: dict) -> None:
    """Raise ZenohConfigError naming the first key of RELAYMAP_OWNS that ``settings`` sets, and why."""
    for path, reason in RELAYMAP_OWNS.items():
        node = settings
        for part in path.split("/"):
            if not isinstance(node, dict) or part not in node:
                break
            node = node[part]
        else:
            raise ZenohConfigError(f"sets {path}, which relaymap keeps: {reason}")


def load(path: Path) -> dict:
    """The file's settings: read at most MAX_FILE_BYTES, parsed as JSON5, an object, none of the keys
    relaymap keeps, and accepted by zenoh. Raises ZenohConfigError saying what is wrong."""
    import json5  # only a process given a file pays for the parser

    path = Path(path)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise ZenohConfigError(f"cannot read it: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ZenohConfigError(f"larger than {MAX_FILE_BYTES // 1024} KiB")
    try:
        settings = json5.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ZenohConfigError("not UTF-8 text") from None
    except RecursionError:
        raise ZenohConfigError("nested too deeply") from None
    except ValueError as e:
        raise ZenohConfigError(f"not valid JSON5: {e}") from None
    if not isinstance(settings, dict):
        raise ZenohConfigError(f"must hold a JSON5 object ({{...}}), not a {type(settings).__name__}")
    refuse_owned(settings)
    build(settings)  # zenoh's own check of every key and value, before anything is merged with it
    return settings


def merged(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: objects merge key by key, anything else (lists too) replaces."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = value
    return out


def build(settings: dict):
    """A zenoh.Config from ``settings``, so that zenoh validates the whole of it. Raises
    ZenohConfigError with zenoh's reason."""
    import zenoh

    try:
        text = json.dumps(settings, allow_nan=False)
    except ValueError:
        raise ZenohConfigError("holds a number that is not finite (NaN or Infinity)") from None
    try:
        return zenoh.Config.from_json5(text)
    except Exception as e:  # zenoh raises ZError: what it expected, not always where
        reason = _reason(e)
    key = _rejected_key(settings)
    raise ZenohConfigError(f"zenoh rejects {key[0]}: {key[1]}" if key else f"zenoh rejects it: {reason}")


def _reason(error: Exception) -> str:
    return str(error).split(" at /")[0]  # without the Rust source location


def _leaves(settings: dict, prefix: tuple = ()):
    for key, value in settings.items():
        if isinstance(value, dict) and value:
            yield from _leaves(value, (*prefix, key))
        else:
            yield (*prefix, key), value


def _rejected_key(settings: dict) -> tuple[str, str] | None:
    """The first key whose value zenoh rejects on its own, and why, to name it in the message (zenoh's
    own message often does not); None when only the combination is rejected."""
    import zenoh

    for path, value in _leaves(settings):
        alone: object = value
        for key in reversed(path):
            alone = {key: alone}
        try:
            zenoh.Config.from_json5(json.dumps(alone))
        except Exception as e:
            return "/".join(str(k) for k in path), _reason(e)
    return None


def endpoints(settings: dict | None, direction: str, mode: str) -> list[str] | None:
    """The endpoints ``settings`` gives under ``direction`` ("connect" or "listen") for ``mode``: a
    list, or zenoh's per-mode object ({"router": [...], "client": [...]}). None when it gives none."""
    value = ((settings or {}).get(direction) or {}).get("endpoints")
    if isinstance(value, dict):
        value = value.get(mode)
    return [str(e) for e in value] if isinstance(value, list) else None
