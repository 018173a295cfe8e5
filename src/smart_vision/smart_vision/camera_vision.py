"""``camera_vision``: the camera node and the vision node in one process, frames handed over without DDS.

Receiving a 2.7 MB 720p frame in an rclpy process costs ~2 ms of CPU per frame (Fast DDS
shared memory → reader history → rcl take → a Python ``bytes``, and an executor wake-up;
docs/latency.md), more than vision's own step. Here the camera's capture thread gives each
new frame to vision (:meth:`VisionNode.offer_frame`: one copy into a newest-only slot), and
a thread of the vision node processes it. The camera node still publishes
``/smart/camera/image_raw`` (and the JPEG) whenever something subscribes, so the dashboard,
the recorder and a vision on another host see the same topic as with two processes.

Both nodes keep their names (``camera``, ``vision``), parameters, topics, services and
diagnostics; a parameters file may hold both nodes' sections (their parameter names differ,
so ``-p NAME:=VALUE`` reaches the one node that declares it). One single-threaded executor
serves both nodes' timers and services.

A fault ends the process, non-zero, so the runner starts it again: the capture thread or
vision's frame thread ending unasked (an exception in it). A camera that only stops
delivering (source failing, frozen) does not: vision then publishes stale worlds.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.task import Future

from smart_camera.camera_node import CameraNode
from smart_camera.exceptions import SourceConfigError
from smart_common.exceptions import ModelError
from smart_ros import params_file
from smart_ros.params import ParameterError
from smart_vision.exceptions import VisionError
from smart_vision.vision_node import VisionNode

EXIT_FAULT = 1  # a part of the process failed while running: the runner restarts it
EXIT_CONFIG = 2  # cannot start (bad parameters, source, files), as the nodes' own main()


class CameraVision:
    """The two nodes, wired: ``ended`` completes with the reason when either part's thread fails."""

    def __init__(self, context=None, camera_overrides: Sequence[Parameter] = (),
                 vision_overrides: Sequence[Parameter] = ()) -> None:
        self.ended: Future = Future()
        kwargs = {} if context is None else {'context': context}
        self.vision = VisionNode(direct=True, on_thread_end=self._end,
                                 parameter_overrides=list(vision_overrides), **kwargs)
        try:
            self.camera = CameraNode(frame_sink=self.vision.offer_frame, on_capture_end=self._end,
                                     parameter_overrides=list(camera_overrides), **kwargs)
        except BaseException:
            self.vision.destroy_node()
            raise

    def _end(self, reason: str) -> None:
        if not self.ended.done():
            self.ended.set_result(reason)

    @property
    def nodes(self) -> tuple[CameraNode, VisionNode]:
        return self.camera, self.vision

    def destroy(self) -> None:
        """Camera first (no more frames offered), then vision."""
        self.camera.destroy_node()
        self.vision.destroy_node()


def main(args: list[str] | None = None) -> int:
    params_file.init(args, 'camera_vision')  # rclpy.init; a bad --params-file: one line, exit 2
    cv2.setNumThreads(2)
    log = rclpy.logging.get_logger('camera_vision')
    try:
        both = CameraVision()
    except SourceConfigError as err:
        log.fatal(f'bad camera source: {err}')
        rclpy.try_shutdown()
        return EXIT_CONFIG
    except (VisionError, ParameterError, ModelError) as err:
        log.fatal(f'cannot start: {err}')
        rclpy.try_shutdown()
        return EXIT_CONFIG
    executor = SingleThreadedExecutor()
    for node in both.nodes:
        executor.add_node(node)
    code = 0
    try:
        # Returns when a part's thread ended unasked (its done callback wakes the executor).
        executor.spin_until_future_complete(both.ended)
        if both.ended.done():
            log.fatal(f'{both.ended.result()}: exiting so that the runner starts camera and vision again')
            code = EXIT_FAULT
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        both.destroy()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
