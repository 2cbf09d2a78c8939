"""A small Python client of the retarget.v1.Retargeter service.

For pipeline tools (Maya, Blender, Houdini). The wire messages come from
retarget_pb2 / retarget_pb2_grpc, generated at build time from
proto/retarget/v1/retarget.proto into build/python/retarget_client/ next to
this file; put build/python on PYTHONPATH (needs python3-grpcio and
python3-protobuf).

Plain-data conventions (dicts and lists, no numpy):
  skeleton = {"joints": [{"name": "Hips", "parent": -1,
                          "rest_translation": [x, y, z],        # optional
                          "rest_rotation": [w, x, y, z],        # optional
                          "rest_scale": [x, y, z]}, ...]}       # optional
             (parents precede children; units as the skeleton's, cm for Mixamo)
  frame    = {"root_translation": [x, y, z],
              "rotations": [[w, x, y, z], ...],  # one local rotation per joint
              "joint_translations": {j: [x, y, z]}}  # optional: joints j > 0 whose
              # translation is animated (6-channel BVH: hips under a ground root)
  answer   = {"index": i, "root_translation": [...], "rotations": [[w,x,y,z], ...],
              "joint_translations": {j: [x, y, z]},     # where the target has them
              "server_latency_us": n, "latency_ms": t}   # latency_ms: stream only

Reference ("retarget") poses: the server retargets motion relative to each
skeleton's reference pose. A rig whose zero pose is a T-pose needs nothing; for
a capture whose zero pose is not one (bones along X, an A-pose), send a frame in
which the performer stands as source_reference_pose (retarget_clip also takes
source_reference_frame=N, a frame of the clip). The answers say how each was
found ("source_reference", "target_reference"; "DOUBTFUL" when no standing pose
was found).

Calls carry "authorization: Bearer <token>" metadata when a token is given.
"""

import time

import grpc

from . import retarget_pb2 as pb
from . import retarget_pb2_grpc as pb_grpc

__all__ = ["Client", "connect", "list_models", "retarget_clip", "stream", "pb", "pb_grpc",
           "skeleton_to_proto", "frame_to_proto", "answer_to_dict"]


class Client:
    """A channel and stub; make one with connect()."""

    def __init__(self, channel, token=None, address=""):
        self.channel = channel
        self.stub = pb_grpc.RetargeterStub(channel)
        self.address = address
        self.metadata = (("authorization", "Bearer " + token),) if token else ()

    def close(self):
        self.channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def connect(addr, token=None, tls_ca=None, timeout=5.0):
    """Connects to addr ("host:port"); raises grpc.FutureTimeoutError when the
    server cannot be reached within `timeout` seconds. tls_ca: a PEM file path
    (or bytes) of the root certificate for TLS; plaintext when None."""
    if tls_ca is None:
        channel = grpc.insecure_channel(addr)
    else:
        pem = tls_ca
        if isinstance(tls_ca, str):
            with open(tls_ca, "rb") as f:
                pem = f.read()
        channel = grpc.secure_channel(addr, grpc.ssl_channel_credentials(root_certificates=pem))
    if timeout:
        grpc.channel_ready_future(channel).result(timeout=timeout)
    return Client(channel, token=token, address=addr)


def _vec3(message, values):
    message.x, message.y, message.z = (float(v) for v in values)


def _quat(message, values):
    message.w, message.x, message.y, message.z = (float(v) for v in values)


def skeleton_to_proto(skeleton):
    """A skeleton dict (see the module doc) as a retarget.v1.Skeleton."""
    out = pb.Skeleton()
    for joint in skeleton["joints"]:
        j = out.joints.add()
        j.name = joint["name"]
        j.parent = int(joint.get("parent", -1))
        _vec3(j.rest_translation, joint.get("rest_translation", (0, 0, 0)))
        _quat(j.rest_rotation, joint.get("rest_rotation", (1, 0, 0, 0)))
        _vec3(j.rest_scale, joint.get("rest_scale", (1, 1, 1)))
    return out


def frame_to_proto(frame, index=0, capture_time_us=0):
    out = pb.Frame(index=index, capture_time_us=capture_time_us)
    _vec3(out.root_translation, frame.get("root_translation", (0, 0, 0)))
    for q in frame["rotations"]:
        _quat(out.rotations.add(), q)
    for joint, t in sorted((int(j), t) for j, t in frame.get("joint_translations", {}).items()):
        entry = out.joint_translations.add(joint=joint)
        _vec3(entry.translation, t)
    return out


def answer_to_dict(answer):
    t = answer.root_translation
    return {
        "index": answer.input_index,
        "root_translation": [t.x, t.y, t.z],
        "rotations": [[q.w, q.x, q.y, q.z] for q in answer.rotations],
        "joint_translations": {e.joint: [e.translation.x, e.translation.y, e.translation.z]
                               for e in answer.joint_translations},
        "server_latency_us": answer.server_latency_us,
        # Input frames before this one the server skipped (overloaded; see
        # stream()'s queue_policy).
        "skipped": list(answer.skipped_input_indices),
    }


_QUEUE_POLICIES = {None: pb.QUEUE_POLICY_DEFAULT, "skip_late": pb.QUEUE_POLICY_SKIP_LATE,
                   "answer_all": pb.QUEUE_POLICY_ANSWER_ALL}


def _open_session(model, source, target, fps, version, contacts=None, source_joint_map=None,
                  target_joint_map=None, queue_policy=None, source_reference_pose=None,
                  target_reference_pose=None):
    if queue_policy not in _QUEUE_POLICIES:
        raise ValueError("queue_policy must be None, 'skip_late' or 'answer_all', not %r"
                         % (queue_policy,))
    session = pb.OpenSession(model=model, version=version, fps=fps,
                             queue_policy=_QUEUE_POLICIES[queue_policy])
    session.source_joint_map.update(source_joint_map or {})
    session.target_joint_map.update(target_joint_map or {})
    if contacts is not None:
        session.contacts = pb.FOOT_CONTACTS_ON if contacts else pb.FOOT_CONTACTS_OFF
    session.source.CopyFrom(skeleton_to_proto(source))
    if target is not None:
        session.target.CopyFrom(skeleton_to_proto(target))
    if source_reference_pose is not None:
        session.source_reference_pose.CopyFrom(frame_to_proto(source_reference_pose))
    if target_reference_pose is not None:
        session.target_reference_pose.CopyFrom(frame_to_proto(target_reference_pose))
    return session


def _opened_dict(opened):
    return {"model": opened.model, "version": opened.version, "device": opened.device,
            "feet_planted": opened.feet_planted,
            "source_reference": opened.source_reference,
            "target_reference": opened.target_reference,
            "source_mapping": opened.source_mapping,
            "target_mapping": opened.target_mapping,
            "target_joints": [j.name for j in opened.target.joints]}


def list_models(client, timeout=30.0):
    """[{"name": ..., "versions": [{"version", "state", "source_skeleton",
    "target_skeleton", "device", "training_step", "failure_reason"}]}]"""
    response = client.stub.ListModels(pb.ListModelsRequest(), timeout=timeout,
                                      metadata=client.metadata)
    return [{
        "name": m.name,
        "versions": [{
            "version": v.version,
            "state": pb.ModelVersion.State.Name(v.state),
            "source_skeleton": v.source_skeleton,
            "target_skeleton": v.target_skeleton,
            "device": v.device,
            "training_step": v.training_step,
            "failure_reason": v.failure_reason,
        } for v in m.versions],
    } for m in response.models]


def retarget_clip(client, model, source, target, frames, fps=30.0, version=0, timeout=300.0,
                  contacts=None, source_joint_map=None, target_joint_map=None,
                  source_reference_pose=None, target_reference_pose=None,
                  source_reference_frame=None):
    """Retargets a whole clip in one RetargetClip call. Returns
    {"model", "version", "device", "feet_planted", "target_joints": [names],
    "frames": [answer dicts]} with one answer per input frame, rotations in the
    target skeleton's order. contacts: True/False plants the feet or not (None:
    the server's default; "feet_planted" says what was done). source_joint_map /
    target_joint_map: {canonical joint: joint name} for rigs whose joint names
    the server does not recognise (e.g. {"Hips": "pelvis", "LeftHand": "hand_l"}).
    source_reference_pose / target_reference_pose: a frame dict in which the
    skeleton stands (see the module doc); source_reference_frame=N takes frame
    N of `frames` as the source's. The result also says how each reference was
    found ("source_reference", "target_reference")."""
    frames = list(frames)
    if source_reference_frame is not None:
        if source_reference_pose is not None:
            raise ValueError("give source_reference_pose or source_reference_frame, not both")
        if not 0 <= source_reference_frame < len(frames):
            raise ValueError("source_reference_frame %r is not a frame of the %d-frame clip"
                             % (source_reference_frame, len(frames)))
        source_reference_pose = frames[source_reference_frame]
    request = pb.RetargetClipRequest(session=_open_session(
        model, source, target, fps, version, contacts, source_joint_map, target_joint_map,
        source_reference_pose=source_reference_pose, target_reference_pose=target_reference_pose))
    for i, frame in enumerate(frames):
        request.frames.append(frame_to_proto(frame, i))
    response = client.stub.RetargetClip(request, timeout=timeout, metadata=client.metadata)
    out = _opened_dict(response.session)
    out["frames"] = [answer_to_dict(f) for f in response.frames]
    return out


def stream(client, model, source, target, frames, fps=30.0, version=0, pace=True,
           timeout=None, contacts=None, source_joint_map=None, target_joint_map=None,
           queue_policy=None, source_reference_pose=None, target_reference_pose=None):
    """Streams `frames` (any iterable of frame dicts, e.g. a live capture) and
    yields one answer dict per frame, in order, as they arrive. A server that
    falls behind skips frames that waited too long (live capture: an old frame
    is worthless): each answer's "skipped" lists the input indices skipped
    before it, so every frame is answered or listed once. queue_policy
    "answer_all" asks for every frame however late; "skip_late" asks for
    skipping on a server that does not skip by default; None = the server's
    (the opened item's "answer_deadline_us", 0 = never skips). With pace=True
    frame i is sent no earlier than start + i / fps (like a capture at fps);
    pass pace=False when the iterator itself blocks on a live source. Each
    answer's "latency_ms" is the time from sending the frame to its answer
    (from the capture_time_us the server echoes).
    contacts, source_joint_map, target_joint_map, source_reference_pose,
    target_reference_pose: as retarget_clip's (a live capture sends its
    calibration frame as source_reference_pose).
    The first item yielded is {"opened": {"model", "version", "device",
    "feet_planted", "answer_deadline_us", "source_reference",
    "target_reference", "target_joints"}}."""
    start = [None]

    def requests():
        yield pb.StreamRequest(open=_open_session(
            model, source, target, fps, version, contacts, source_joint_map, target_joint_map,
            queue_policy, source_reference_pose, target_reference_pose))
        start[0] = time.monotonic()
        for i, frame in enumerate(frames):
            if pace:
                delay = start[0] + i / fps - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            capture_us = int(time.monotonic() * 1e6)
            yield pb.StreamRequest(frame=frame_to_proto(frame, i, capture_us))

    for response in client.stub.Stream(requests(), timeout=timeout, metadata=client.metadata):
        if response.HasField("opened"):
            opened = _opened_dict(response.opened)
            opened["answer_deadline_us"] = response.opened.answer_deadline_us
            yield {"opened": opened}
        else:
            answer = answer_to_dict(response.frame)
            answer["latency_ms"] = (time.monotonic() * 1e6 - response.frame.capture_time_us) / 1e3
            yield answer
