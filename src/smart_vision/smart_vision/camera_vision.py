"""``camera_vision``: the camera node and the vision node in one process, frames handed over without DDS.

Receiving a 2.7 MB 720p frame in an rclpy process costs ~2 ms of CPU per frame (Fast DDS
shared memory → reader history → rcl take → a Python ``bytes``, and an executor wake-up;
docs/latency.md), more than vision's own step. Here the camera's capture thread gives each
new frame to vision (:meth:`VisionNode.offer_frame`: one copy into a newest-only slot), and
a thread of the vision node processes it. The camera node still publishes
``/smart/camera/image_raw`` (and the JPEG) whenever something subscribes, so the dashboard,
the recorder and a vision on another host see the same topic as with two processes.

Both nodes keep their names (``camera``, ``vision``), parameters, topics, services and
diagnostics. Parameters files are read per node as usual (each its own section). A
``-p NAME:=VALUE`` would reach both nodes, and each refuses names it does not know, so
:func:`split_params` gives it to the one node whose parameters have that name (the two sets
differ); other names stay on the command line for both. One single-threaded executor serves
both nodes' timers and services::

    ros2 run smart_vision camera_vision --ros-args --params-file config/camera.yaml \
        --params-file config/vision.yaml -p source:=http://127.0.0.1:8090/snapshot.bmp

While the arena is idle (nothing moved for a second) vision tells the camera, which then
reads frames at its ``idle_rate`` (10 fps) until something moves (docs/vision.md, "Idle").

A fault ends the process, non-zero, so the runner starts it again: the capture thread or
vision's frame thread ending unasked (an exception in it). A camera that only stops
delivering (source failing, frozen) does not: vision then publishes stale worlds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
import yaml

from smart_camera.camera_node import CameraConfig, CameraNode
from smart_camera.exceptions import SourceConfigError
from smart_common.exceptions import ModelError
from smart_ros import params_file
from smart_ros.params import ParameterError
from smart_vision.exceptions import VisionError
from smart_vision.vision_node import VisionNode, VisionNodeConfig

EXIT_FAULT = 1  # a part of the process failed while running: the runner restarts it
EXIT_CONFIG = 2  # cannot start (bad parameters, source, files), as the nodes' own main()


class CameraVision:
    """The two nodes, wired: ``ended`` completes with the reason when either part's thread fails."""

    def __init__(self, context=None, camera_overrides: Sequence[Parameter] = (),
                 vision_overrides: Sequence[Parameter] = ()) -> None:
        self.ended: Future = Future()
        kwargs = {} if context is None else {'context': context}
        self.camera: CameraNode | None = None
        self.vision = VisionNode(direct=True, on_thread_end=self._end, on_idle=self._idle,
                                 parameter_overrides=list(vision_overrides), **kwargs)
        try:
            self.camera = CameraNode(frame_sink=self.vision.offer_frame, on_capture_end=self._end,
                                     parameter_overrides=list(camera_overrides), **kwargs)
        except BaseException:
            self.vision.destroy_node()
            raise

    def _idle(self, longest: float | None) -> None:
        """Vision says the arena is idle (or no longer): the camera paces itself by it."""
        if self.camera is not None:
            self.camera.set_idle(longest)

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


def split_params(argv: Sequence[str]) -> tuple[list[str], list[Parameter], list[Parameter]]:
    """``argv`` without the ``-p`` of either node's parameters, and those as (camera, vision) overrides.

    Values are read as YAML, as rcl reads ``-p`` values; ``-p`` of other names (``use_sim_time``,
    a typo) stay in the returned argv, for both nodes (each refuses a name it does not know).
    """
    camera_names = {f.name for f in fields(CameraConfig)}
    vision_names = {f.name for f in fields(VisionNodeConfig)}
    rest: list[str] = []
    camera: list[Parameter] = []
    vision: list[Parameter] = []
    inside, i = False, 0
    while i < len(argv):
        arg = argv[i]
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('-p', '--param') and i + 1 < len(argv):
            name, sep, text = argv[i + 1].partition(':=')
            target = camera if name in camera_names else vision if name in vision_names else None
            if sep and target is not None:
                target.append(Parameter(name, value=yaml.safe_load(text) if text else ''))
                i += 2
                continue
        rest.append(arg)
        i += 1
    return rest, camera, vision


def refuse_unknown_to_both(nodes: Sequence[Node]) -> None:
    """A value (parameters file or ``-p``) that neither node declared is a typo: ParameterError naming it.

    Each node is given the values of both (one parameters file, one ``-p`` list), so a name counts as
    unknown only when no node of the process declared it.
    """
    unknown: set[str] = set()
    for node in nodes:
        overrides = getattr(node, '_parameter_overrides', {}) or {}
        unknown |= {k for k in overrides if not k.startswith('qos_overrides.')}
    unknown = {k for k in unknown if not any(node.has_parameter(k) for node in nodes)}
    if unknown:
        name = sorted(unknown)[0]
        raise ParameterError('camera_vision', name, ParameterError.UNKNOWN,
                             f'unknown parameter(s) {", ".join(sorted(unknown))} (from a parameters file or -p): '
                             'neither camera nor vision has it')


def main(args: list[str] | None = None) -> int:
    try:
        argv, camera_overrides, vision_overrides = split_params(sys.argv if args is None else args)
    except yaml.YAMLError as err:
        rclpy.logging.get_logger('camera_vision').fatal(f'cannot start: a -p value is not YAML: {err}')
        return EXIT_CONFIG
    params_file.init(argv, 'camera_vision')  # rclpy.init; a bad --params-file: one line, exit 2
    log = rclpy.logging.get_logger('camera_vision')
    try:
        both = CameraVision(camera_overrides=camera_overrides, vision_overrides=vision_overrides)
        refuse_unknown_to_both(both.nodes)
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
