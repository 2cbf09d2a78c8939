"""ctest ClientPython.Import: the generated Python client module imports and
builds valid messages (no server needed). Running it against the real server
waits for server/ (see the client report)."""

import sys
import unittest

import retarget_client
import humanoid_rig


class PythonClientTest(unittest.TestCase):
    def test_generated_modules(self):
        self.assertTrue(hasattr(retarget_client.pb_grpc, "RetargeterStub"))
        self.assertEqual(retarget_client.pb.DESCRIPTOR.package, "retarget.v1")

    def test_skeleton_and_frames(self):
        skeleton = retarget_client.skeleton_to_proto(humanoid_rig.SOURCE)
        self.assertEqual(len(skeleton.joints), 22)
        self.assertEqual([j.name for j in skeleton.joints[:3]], ["Hips", "Spine", "Spine1"])
        self.assertEqual(skeleton.joints[1].parent, 0)
        self.assertAlmostEqual(skeleton.joints[0].rest_translation.y, 94)
        self.assertAlmostEqual(skeleton.joints[0].rest_rotation.w, 1)
        # The target stands on shorter legs: its hips are lower.
        target = retarget_client.skeleton_to_proto(humanoid_rig.TARGET)
        self.assertLess(target.joints[0].rest_translation.y, 94)
        frames = humanoid_rig.walk_frames(4)
        frame = retarget_client.frame_to_proto(frames[2], 2, 123)
        self.assertEqual(frame.index, 2)
        self.assertEqual(frame.capture_time_us, 123)
        self.assertEqual(len(frame.rotations), 22)
        for q in frame.rotations:  # unit quaternions
            self.assertAlmostEqual(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z, 1, places=5)
        wire = retarget_client.pb.StreamRequest(frame=frame).SerializeToString()
        back = retarget_client.pb.StreamRequest.FromString(wire)
        self.assertEqual(back.frame.index, 2)

    def test_unreachable_server_times_out(self):
        import grpc
        with self.assertRaises(grpc.FutureTimeoutError):
            retarget_client.connect("127.0.0.1:1", timeout=0.5)


if __name__ == "__main__":
    sys.exit(unittest.main())
