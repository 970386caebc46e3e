"""Who may join the fleet bus, who may command: zenoh authentication and access control, from files.

The bus listens on loopback only unless told otherwise; an endpoint beyond loopback must be
authenticated (``check_listen``), by either of zenoh's two mechanisms:

- **user/password** (zenoh ``transport/auth/usrpwd``): the listening end names a *users file*
  (zenoh's dictionary: one ``user:password`` per line); every peer must prove one of those pairs
  (a challenge-response: the password itself does not cross the wire, the traffic is not encrypted).
  A connecting end names its own *credentials file* (one ``user:password`` line).
- **mutual TLS** (zenoh ``tls/`` endpoints, ``transport/link/tls``): a root CA file, this end's
  certificate and key files; both ends present certificates and check the other's against the
  CA. A peer's identity is its certificate's common name (CN).

With authentication on, access control is on too (zenoh ``access_control``, enforced in the
station's own session before any of our code sees a message), default deny:

- ``commanders`` (usernames or certificate CNs) see the fleet and may query ``cmd/<verb>``;
- ``observers`` see the fleet (state, formation, events, liveliness) and nothing else: their
  queries on ``cmd/**`` are dropped by zenoh, and the station's command queryables are not even
  declared to them (so their client learns at once that nobody serves it a command);
- any other peer, authenticated or not, sees nothing and commands nothing.

Secrets come from files, never from the command line. Nothing here opens a socket; the builders
return JSON-able fragments for ``gcs.bus.node.BusConfig.to_zenoh``.
"""

from __future__ import annotations

import ipaddress
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavwire import loose_permissions

logger = logging.getLogger(__name__)

LOOPBACK_NAMES = frozenset({"localhost", "ip6-localhost"})
TLS_PROTOCOLS = frozenset({"tls", "quic"})

README_HINT = "see README 'Securing the bus and the links'"


class BusAuthError(ValueError):
    """A bus security setting that cannot work; the text is one line for the user."""


def endpoint_host(endpoint: str) -> tuple[str, str]:
    """``proto/HOST:PORT[#...]`` → (proto, HOST) with IPv6 brackets removed."""
    proto, _, rest = endpoint.partition("/")
    rest = rest.split("#", 1)[0].split("?", 1)[0]
    host = rest.rpartition(":")[0] if ":" in rest else rest
    return proto, host.strip("[]")


def is_loopback(endpoint: str) -> bool:
    """Does ``endpoint`` listen on loopback only? (127.0.0.0/8, ::1, localhost; unix sockets too)."""
    proto, host = endpoint_host(endpoint)
    if proto.startswith("unixsock"):
        return True
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name: it may resolve to anything


def _readable(flag: str, path: str) -> str:
    p = Path(path)
    if not p.is_file():
        raise BusAuthError(f"{flag}: {path}: no such file")
    try:
        p.read_bytes()
    except OSError as exc:
        raise BusAuthError(f"{flag}: {path}: {exc.strerror or exc}") from None
    return str(p.resolve())


def read_credentials(path: str, flag: str = "bus credentials") -> tuple[str, str]:
    """One ``user:password`` line (the format of a zenoh users-file line)."""
    _readable(flag, path)
    try:
        lines = [ln.strip() for ln in Path(path).read_text(encoding="utf-8").splitlines() if ln.strip()]
    except UnicodeDecodeError:
        raise BusAuthError(f"{flag}: {path}: not UTF-8 text") from None
    user, sep, password = lines[0].partition(":") if len(lines) == 1 else ("", "", "")
    if not sep or not user or not password:
        raise BusAuthError(f"{flag}: {path}: expected one line 'user:password'")
    return user, password


def read_users(path: str, flag: str = "bus users file") -> tuple[str, ...]:
    """The user names of a zenoh users file (``user:password`` lines); checks the format."""
    _readable(flag, path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise BusAuthError(f"{flag}: {path}: not UTF-8 text") from None
    users = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        user, sep, password = line.strip().partition(":")
        if not sep or not user or not password:
            raise BusAuthError(f"{flag}: {path}: line {n}: expected 'user:password'")
        users.append(user)
    if not users:
        raise BusAuthError(f"{flag}: {path}: no 'user:password' line")
    return tuple(users)


@dataclass(frozen=True)
class BusAuth:
    """How one bus end authenticates (file paths; never the secrets themselves) and, on the
    station, who may do what. Every path is checked (exists, readable, format) at construction."""

    users_file: str | None = None  # listening end: zenoh users file (user:password lines)
    credentials_file: str | None = None  # this end's own user:password (one line)
    tls_ca_file: str | None = None  # root CA that signs every certificate on the bus
    tls_cert_file: str | None = None  # this end's certificate (PEM)
    tls_key_file: str | None = None  # ... and its private key (PEM)
    commanders: tuple[str, ...] = ()  # usernames / certificate CNs that may command
    observers: tuple[str, ...] = ()  # usernames / certificate CNs that may only watch
    stations: tuple[str, ...] = ()  # a router's: usernames / CNs of ground stations (publish, serve commands)

    def __post_init__(self) -> None:
        for secret in (self.users_file, self.credentials_file, self.tls_key_file):
            loose = None if secret is None else loose_permissions(secret)
            if loose is not None:
                logger.warning("fleet bus: %s", loose)
        if self.users_file is not None:
            users = read_users(self.users_file, "--bus-users")
            unknown = [u for u in (*self.commanders, *self.observers, *self.stations)
                       if u not in users and not self.mutual_tls]
            if unknown:
                raise BusAuthError(f"--bus-users: {self.users_file}: no user {unknown[0]!r} "
                                   f"(named by --bus-commander/--bus-observer)")
        if self.credentials_file is not None:
            read_credentials(self.credentials_file, "--bus-credentials")
        tls = (self.tls_ca_file, self.tls_cert_file, self.tls_key_file)
        if any(p is not None for p in tls) and not all(p is not None for p in tls):
            raise BusAuthError("bus TLS needs all three files: --bus-tls-ca, --bus-tls-cert and --bus-tls-key")
        for flag, p in zip(("--bus-tls-ca", "--bus-tls-cert", "--bus-tls-key"), tls, strict=True):
            if p is not None:
                _readable(flag, p)
        both = set(self.commanders) & set(self.observers)
        if both:
            raise BusAuthError(f"{sorted(both)[0]!r} is both a commander and an observer of the bus")
        both = set(self.stations) & (set(self.commanders) | set(self.observers))
        if both:
            raise BusAuthError(f"{sorted(both)[0]!r} is both a ground station and a commander/observer of the bus")

    @property
    def mutual_tls(self) -> bool:
        return self.tls_cert_file is not None

    @property
    def authenticates(self) -> bool:
        """Does the listening end authenticate its peers (so the access control can name them)?"""
        return self.users_file is not None or self.mutual_tls

    def role_of(self, identity: str | None) -> str:
        """"commander", "observer" or "none" for an authenticated identity (a CN or a username)."""
        if identity in self.commanders:
            return "commander"
        if identity in self.observers:
            return "observer"
        return "none"

    def zenoh_fragments(self, fleet: str) -> dict[str, Any]:
        """Config path → JSON-able value for every zenoh setting this auth implies."""
        out: dict[str, Any] = {}
        if self.users_file is not None:
            out["transport/auth/usrpwd/dictionary_file"] = str(Path(self.users_file).resolve())
        if self.credentials_file is not None:
            user, password = read_credentials(self.credentials_file, "--bus-credentials")
            out["transport/auth/usrpwd/user"] = user
            out["transport/auth/usrpwd/password"] = password
        if self.mutual_tls:
            ca, cert, key = (str(Path(p).resolve()) for p in (self.tls_ca_file, self.tls_cert_file,
                                                               self.tls_key_file) if p is not None)
            out["transport/link/tls"] = {
                "root_ca_certificate": ca,
                "listen_certificate": cert, "listen_private_key": key,
                "connect_certificate": cert, "connect_private_key": key,
                "enable_mtls": True,
            }
        if self.commanders or self.observers or self.stations:
            out["access_control"] = access_control(fleet, self.commanders, self.observers, self.stations)
        return out


ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
                "liveliness_query", "declare_liveliness_subscriber")


def access_control(fleet: str, commanders: tuple[str, ...], observers: tuple[str, ...],
                   stations: tuple[str, ...] = ()) -> dict[str, Any]:
    """The zenoh ACL of the bus's gate, default deny: the station's own session, or a ``gcs
    router`` between hosts (the flows are the same seen from either: ingress is what a peer sends
    in). Watchers see ``skein/<fleet>/**``, commanders also query ``skein/<fleet>/cmd/**``;
    ``stations`` (a router's only) are ground stations: they publish the fleet and serve the
    commands, everything on ``skein/<fleet>/**`` both ways. An identity is matched as a username
    or as a certificate CN."""
    everything = [f"skein/{fleet}/**"]
    commands = [f"skein/{fleet}/cmd/**"]
    rules = [
        {"id": "watch-in", "permission": "allow", "flows": ["ingress"], "key_exprs": everything,
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]},
        {"id": "watch-out", "permission": "allow", "flows": ["egress"], "key_exprs": everything,
         "messages": ["put", "delete", "liveliness_token", "reply"]},
        {"id": "command-in", "permission": "allow", "flows": ["ingress"], "key_exprs": commands,
         "messages": ["query"]},
        {"id": "command-out", "permission": "allow", "flows": ["egress"], "key_exprs": commands,
         "messages": ["declare_queryable", "reply"]},
    ]
    if stations:
        rules.append({"id": "station", "permission": "allow", "flows": ["ingress", "egress"], "key_exprs": everything,
                      "messages": list(ALL_MESSAGES)})
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role, names, granted in (("commanders", commanders, ["watch-in", "watch-out", "command-in", "command-out"]),
                                 ("observers", observers, ["watch-in", "watch-out"]),
                                 ("stations", stations, ["station"])):
        if not names:
            continue
        subjects += [{"id": f"{role}-users", "usernames": list(names)},
                     {"id": f"{role}-certs", "cert_common_names": list(names)}]
        policies.append({"id": role, "rules": granted, "subjects": [f"{role}-users", f"{role}-certs"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def check_listen(listen: tuple[str, ...], auth: BusAuth) -> None:
    """The station's checks: refuse a listen endpoint beyond loopback that nobody has to
    authenticate to, a TLS endpoint without certificates, and authentication without roles (or
    roles without authentication): one line naming the endpoint or the flags."""
    if auth.authenticates and not (auth.commanders or auth.observers or auth.stations):
        raise BusAuthError("bus authentication is on: name who may command (--bus-commander NAME) "
                           "and who may only watch (--bus-observer NAME)")
    if (auth.commanders or auth.observers or auth.stations) and not auth.authenticates:
        raise BusAuthError("--bus-commander/--bus-observer need bus authentication (--bus-users FILE or "
                           "--bus-tls-ca/--bus-tls-cert/--bus-tls-key)")
    for ep in listen:
        proto, _ = endpoint_host(ep)
        if proto in TLS_PROTOCOLS and not auth.mutual_tls:
            raise BusAuthError(f"fleet bus endpoint {ep}: {proto}/ needs --bus-tls-ca, --bus-tls-cert and "
                               f"--bus-tls-key")
        if is_loopback(ep):
            continue
        if auth.users_file is not None or (proto in TLS_PROTOCOLS and auth.mutual_tls):
            continue
        raise BusAuthError(f"fleet bus endpoint {ep} is not loopback: refusing to listen without authentication "
                           f"(give --bus-users FILE, or a tls/ endpoint with --bus-tls-ca/--bus-tls-cert/"
                           f"--bus-tls-key; {README_HINT})")


def add_arguments(parser: Any, *, station: bool) -> None:
    """The ``--bus-*`` security flags (``gcs``: ``station=True``; ``gcs tui``: the connecting end's)."""
    g = parser.add_argument_group("fleet bus security (files; README 'Securing the bus and the links')")
    if station:
        g.add_argument("--bus-users", metavar="FILE",
                       help="zenoh user/password authentication: FILE has one 'user:password' per line; "
                            "every bus peer must log in as one of them")
    g.add_argument("--bus-credentials", metavar="FILE",
                   help="log in to the bus as the 'user:password' on FILE's one line")
    g.add_argument("--bus-tls-ca", metavar="FILE", help="mutual TLS: the root CA certificate (PEM) of the bus")
    g.add_argument("--bus-tls-cert", metavar="FILE", help="mutual TLS: this end's certificate (PEM)")
    g.add_argument("--bus-tls-key", metavar="FILE", help="mutual TLS: this end's private key (PEM)")
    if station:
        g.add_argument("--bus-commander", action="append", metavar="NAME",
                       help="a user name or certificate CN that may command, repeatable")
        g.add_argument("--bus-observer", action="append", metavar="NAME",
                       help="a user name or certificate CN that may only watch (its commands are refused), "
                            "repeatable")


def from_arguments(args: Any, defaults: Any = None, base_dir: Path | None = None) -> BusAuth:
    """A ``BusAuth`` from the flags, falling back to ``defaults`` (a ``[bus]`` section: same names);
    relative paths from ``defaults`` are taken from ``base_dir`` (the config file's directory)."""
    def pick(flag: str, key: str) -> str | None:
        value = getattr(args, flag, None)
        if value is not None:
            return str(value)
        value = getattr(defaults, key, None)
        if value is None:
            return None
        path = Path(value)
        return str(path if path.is_absolute() or base_dir is None else base_dir / path)

    def names(flag: str, key: str) -> tuple[str, ...]:
        value = getattr(args, flag, None)
        return tuple(value) if value else tuple(getattr(defaults, key, ()) or ())

    return BusAuth(users_file=pick("bus_users", "users_file"),
                   credentials_file=pick("bus_credentials", "credentials_file"),
                   tls_ca_file=pick("bus_tls_ca", "tls_ca_file"), tls_cert_file=pick("bus_tls_cert", "tls_cert_file"),
                   tls_key_file=pick("bus_tls_key", "tls_key_file"),
                   commanders=names("bus_commander", "commanders"), observers=names("bus_observer", "observers"))
