"""An IPFS repository for a private node: its identity and its one swarm address.

Written here rather than by the library's `CreateRepo`, for two reasons: `CreateRepo` makes a
2048-bit RSA key (1-2.5 s on these machines) where an Ed25519 key takes microseconds, and the
peer id must be known before any node starts, so that every node's config can name the others.

It is cut off from the public network on purpose: no bootstrap peers, no MDNS, no routing,
one TCP listener on a loopback port (never 4001, algod LocalNet's port). Which peers it dials is
the node host's business (`market.content.node`: the library runs no Peering service). Blocks
travel between peers over bitswap.
"""

from __future__ import annotations

import base64
import json
import os
from dataclasses import dataclass
from pathlib import Path

from multiformats import multibase, multihash
from nacl.signing import SigningKey

REPO_VERSION = "14"  # the repository format of Kubo v0.22, the library's version
# The on-disk summary of the Datastore.Spec below; Kubo refuses to open a repo where they differ.
DATASTORE_SPEC = (
    '{"mounts":[{"mountpoint":"/blocks","path":"blocks","shardFunc":"/repo/flatfs/shard/v1/'
    'next-to-last/2","type":"flatfs"},{"mountpoint":"/","path":"datastore","type":"levelds"}],'
    '"type":"mount"}'
)
_ED25519 = b"\x08\x01"  # libp2p crypto.pb KeyType Ed25519 (field 1 = 1)


@dataclass(frozen=True)
class NodeIdentity:
    """A libp2p identity: the peer id and the private key as Kubo's config stores them."""

    peer_id: str
    private_key: str  # base64 of the libp2p PrivateKey protobuf

    @classmethod
    def from_seed(cls, seed: bytes) -> NodeIdentity:
        """The Ed25519 identity of a 32-byte seed (a peer id starting 12D3KooW)."""
        key = SigningKey(seed)
        public = bytes(key.verify_key)
        public_pb = _ED25519 + b"\x12\x20" + public
        private_pb = _ED25519 + b"\x12\x40" + seed + public
        peer_id = multibase.encode(multihash.wrap(public_pb, "identity"), "base58btc")[1:]
        return cls(peer_id, base64.b64encode(private_pb).decode())

    @classmethod
    def new(cls) -> NodeIdentity:
        return cls.from_seed(os.urandom(32))


@dataclass(frozen=True)
class NodeAddress:
    """Where a node listens and who it is: `/ip4/127.0.0.1/tcp/PORT/p2p/PEERID`."""

    peer_id: str
    swarm_port: int
    host: str = "127.0.0.1"

    @property
    def multiaddr(self) -> str:
        return f"/ip4/{self.host}/tcp/{self.swarm_port}/p2p/{self.peer_id}"


def node_config(identity: NodeIdentity, *, swarm_port: int) -> dict:
    """Kubo's config for a node on one loopback port, with no way onto the public network."""
    if not 1024 <= swarm_port <= 65535 or swarm_port == 4001:
        raise ValueError(f"swarm port must be a free port in 1024..65535, not 4001 ({swarm_port})")
    return {
        "Identity": {"PeerID": identity.peer_id, "PrivKey": identity.private_key},
        "Datastore": {
            "StorageMax": "10GB",
            "StorageGCWatermark": 90,
            "GCPeriod": "1h",
            "Spec": {
                "type": "mount",
                "mounts": [
                    {
                        "mountpoint": "/blocks",
                        "prefix": "flatfs.datastore",
                        "type": "measure",
                        "child": {
                            "type": "flatfs",
                            "path": "blocks",
                            "shardFunc": "/repo/flatfs/shard/v1/next-to-last/2",
                            "sync": True,
                        },
                    },
                    {
                        "mountpoint": "/",
                        "prefix": "leveldb.datastore",
                        "type": "measure",
                        "child": {"type": "levelds", "path": "datastore", "compression": "none"},
                    },
                ],
            },
            "HashOnRead": False,
            "BloomFilterSize": 0,
        },
        "Addresses": {
            "Swarm": [f"/ip4/127.0.0.1/tcp/{swarm_port}"],
            "Announce": [],
            "AppendAnnounce": [],
            "NoAnnounce": [],
            "API": [],
            "Gateway": [],
        },
        "Bootstrap": [],
        "Discovery": {"MDNS": {"Enabled": False}},
        "Routing": {"Type": "none"},
        "Swarm": {
            "DisableNatPortMap": True,
            "RelayClient": {"Enabled": False},
            "RelayService": {"Enabled": False},
            "Transports": {"Network": {"QUIC": False, "WebTransport": False, "Websocket": False}},
        },  # fmt: skip
        "AutoNAT": {"ServiceMode": "disabled"},
        "Reprovider": {"Interval": "0"},
        "Pubsub": {"Enabled": False},
        "Experimental": {},
        "Plugins": {"Plugins": None},
        "Pinning": {"RemoteServices": {}},
        "Ipns": {},
        "DNS": {"Resolvers": {}},
        "Gateway": {"HTTPHeaders": {}, "RootRedirect": "", "NoFetch": False},
        "API": {"HTTPHeaders": {}},
        "Mounts": {"IPFS": "/ipfs", "IPNS": "/ipns", "FuseAllowOther": False},
        "Migration": {"DownloadSources": [], "Keep": ""},
        "Provider": {},
        "Internal": {},
    }


def write_repo(path: Path, identity: NodeIdentity, *, swarm_port: int) -> Path:
    """Create (or rewrite the config of) the repository at `path`; its blocks are kept."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    (path / "keystore").mkdir(mode=0o700, exist_ok=True)
    spec = node_config(identity, swarm_port=swarm_port)
    (path / "datastore_spec").write_text(DATASTORE_SPEC)  # what Kubo derives from the Spec
    (path / "version").write_text(REPO_VERSION + "\n")
    config = path / "config"
    config.write_text(json.dumps(spec, indent=2) + "\n")
    config.chmod(0o600)
    return path
