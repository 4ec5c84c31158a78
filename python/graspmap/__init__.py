"""graspmap: graspability maps for multi-finger hands (Hertkorn 2015, Ch. 3-4).

    import graspmap
    m = graspmap.load_map("build/maps/default.h5")
    hand = graspmap.Hand("dlr_hit2_like")
    obj = graspmap.Object("cylinder")
    plan = graspmap.plan(hand, obj, m.pose_of(0))

Results carry the fields the CLI's ``--json`` prints (``graspmap plan --json`` and so on),
as dicts with numeric lists as NumPy arrays. Map columns are read-only NumPy views of the
loaded file. Errors are ``graspmap.Error`` (a ValueError) with the message the CLI prints.
See python/README.md.
"""
import json as _json

from ._graspmap import Error, Hand, Map, Object, __version__, icr, plan, rate  # noqa: F401
from . import _graspmap

Error.__doc__ = ("A graspmap error: bad input (a file, field or value, named in the message) or a result that "
                 "cannot be computed. A ValueError; the message is the one the CLI prints.")

__all__ = ["Error", "Hand", "Map", "Object", "load_map", "quality", "icr", "plan", "rate", "connect", "__version__"]


def load_map(path):
    """Reads a map file (HDF5, store/SCHEMA.md) whole: ``.meta`` (as ``graspmap map info
    --json``), ``.poses`` and ``.voxels`` (dicts of NumPy views), ``.grid``,
    ``.orientations``, ``pose_of(row)`` and ``rows_in_voxel(v)``."""
    return Map(path)


def _plain(value):
    """NumPy arrays and scalars to lists and floats, for the contacts JSON."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def quality(contacts, mu=None, cone_edges=None, **fields):
    """Force closure, epsilon and the largest disturbance along ``direction`` (Alg. 5,
    Alg. 6, the exact LP) of a grasp, as ``graspmap quality --json``.

    contacts: dicts with p, n (inward unit normal) and optionally s, jacobian and
    tau_max, or an [N, 6] array of p, n rows. Other fields of the contacts file
    (contact_model, torque_reference, torque_scale, torsion_coefficient, direction)
    are keyword arguments."""
    if hasattr(contacts, "shape") and len(getattr(contacts, "shape")) == 2:
        if contacts.shape[1] != 6:
            raise Error(f"quality(): contacts has shape {tuple(contacts.shape)}; need [N, 6] rows of p, n or a list of dicts")
        contacts = [{"p": row[:3], "n": row[3:]} for row in contacts]
    spec = {"contacts": _plain(list(contacts))}
    if mu is not None:
        spec["mu"] = mu
    if cone_edges is not None:
        spec["cone_edges"] = cone_edges
    spec.update(_plain(fields))
    return _graspmap._quality(_json.dumps(spec))


def connect(address, timeout=5.0):
    """The gRPC client of a running ``graspmap serve``: returns (pb, stub), the messages
    module graspmap.v1.graspmap_pb2 and a GraspMapStub on an insecure channel (use
    grpc.secure_channel and graspmap.v1.graspmap_pb2_grpc for TLS). Waits up to
    ``timeout`` s for the channel (ConnectionError naming the address if none answers).
    graspmap.client has request helpers
    (approach_request, scene_from_json)."""
    import grpc

    from .v1 import graspmap_pb2, graspmap_pb2_grpc

    channel = grpc.insecure_channel(address)
    try:
        grpc.channel_ready_future(channel).result(timeout=timeout)
    except grpc.FutureTimeoutError:
        channel.close()
        # (issue 42: grpc's own timeout error has an empty message)
        raise ConnectionError(f"no graspmap server answers at {address} within {timeout} s "
                              "(is `graspmap serve` running there?)") from None
    return graspmap_pb2, graspmap_pb2_grpc.GraspMapStub(channel)
