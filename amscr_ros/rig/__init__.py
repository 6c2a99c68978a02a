"""The rig: coils, their driver and backends, scenes, the simulated robot and camera.

What callers need is importable from here (``from amscr_ros.rig import CoilDriver``);
the modules behind it are the rig's internal layout and may move:

- coils (:mod:`~amscr_ros.rig.coils`): calibration K, field <-> currents, the vector
  current limit, ``config/rig.yaml``;
- the driver (:mod:`~amscr_ros.rig.driver`): states, ramp, watchdog, trips, without ROS;
- backends (:mod:`~amscr_ros.rig.backends`): the protocol, the registry and the
  implementations (simulated, SCPI supplies);
- scenes (:mod:`~amscr_ros.rig.scene`) and their effects: coils
  (:mod:`~amscr_ros.rig.coil_effects`), robot (:mod:`~amscr_ros.rig.plant`), camera
  (:mod:`~amscr_ros.rig.camera_effects`);
- the simulated robot (:class:`RobotPlant`), robot and experiment files, the camera
  renderer.

Every error raised on purpose derives from :class:`RigError` (:mod:`amscr_ros.rig.errors`);
invalid input from :class:`RigInputError` (also a ``ValueError``).

Names load on first use (PEP 562), so that importing the coil model does not pull in
OpenCV or the energy model: a coil driver starts without them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from amscr_ros.lazy import lazy_exports
from amscr_ros.rig.errors import (
    BackendError,
    CoilError,
    DriverError,
    ExperimentError,
    InstrumentError,
    RigConfigError,
    RigError,
    RigInputError,
    RobotConfigError,
    SceneError,
)

_LAZY: dict[str, str] = {
    # coils
    "CoilCalibration": "coils",
    "LimitedCurrents": "coils",
    "RigConfig": "coils",
    "currents_for_field": "coils",
    "field_from_currents": "coils",
    "field_magnitude_direction": "coils",
    "in_plane_field": "coils",
    "limit_currents": "coils",
    "load_rig_config": "coils",
    "rig_config_from_dict": "coils",
    # driver
    "CoilDriver": "driver",
    "DriverMode": "driver",
    "DriverState": "driver",
    "Transition": "driver",
    # the simulated rig's view of the driver
    "DriverLink": "driver_link",
    # backends
    "BACKENDS": "backends",
    "BackendStatus": "backends",
    "CoilBackend": "backends",
    "SimulatedCoilBackend": "backends",
    "make_backend": "backends",
    # scenes
    "Scene": "scene",
    "known_effects": "scene",
    "load_scene": "scene",
    "register_effect": "scene",
    # robot, experiments
    "PlantState": "plant",
    "RobotPlant": "plant",
    "known_robots": "robot_config",
    "load_robot": "robot_config",
    "Experiment": "experiment",
    "Segment": "experiment",
    "load_experiment": "experiment",
    # camera
    "DEFAULT_CAMERA": "camera",
    "CameraError": "camera",
    "CameraSpec": "camera",
    "camera_info": "camera",
    "render_robot": "camera",
    "apply_camera_effects": "camera_effects",
    "distortion_coefficients": "camera_effects",
    "render_frame": "camera_scene",
}

__all__ = [
    "BACKENDS",
    "BackendError",
    "BackendStatus",
    "CameraError",
    "CameraSpec",
    "CoilBackend",
    "CoilCalibration",
    "CoilDriver",
    "CoilError",
    "DEFAULT_CAMERA",
    "DriverError",
    "DriverLink",
    "DriverMode",
    "DriverState",
    "Experiment",
    "ExperimentError",
    "InstrumentError",
    "LimitedCurrents",
    "PlantState",
    "RigConfig",
    "RigConfigError",
    "RigError",
    "RigInputError",
    "RobotConfigError",
    "RobotPlant",
    "Scene",
    "SceneError",
    "Segment",
    "SimulatedCoilBackend",
    "Transition",
    "apply_camera_effects",
    "camera_info",
    "currents_for_field",
    "distortion_coefficients",
    "field_from_currents",
    "field_magnitude_direction",
    "in_plane_field",
    "known_effects",
    "known_robots",
    "limit_currents",
    "load_experiment",
    "load_rig_config",
    "load_robot",
    "load_scene",
    "make_backend",
    "register_effect",
    "render_frame",
    "render_robot",
    "rig_config_from_dict",
]


if TYPE_CHECKING:  # the names for type checkers and IDEs (loaded lazily at run time)
    from amscr_ros.rig.backends import (
        BACKENDS,
        BackendStatus,
        CoilBackend,
        SimulatedCoilBackend,
        make_backend,
    )
    from amscr_ros.rig.camera import (
        DEFAULT_CAMERA,
        CameraError,
        CameraSpec,
        camera_info,
        render_robot,
    )
    from amscr_ros.rig.camera_effects import apply_camera_effects, distortion_coefficients
    from amscr_ros.rig.camera_scene import render_frame
    from amscr_ros.rig.coils import (
        CoilCalibration,
        LimitedCurrents,
        RigConfig,
        currents_for_field,
        field_from_currents,
        field_magnitude_direction,
        in_plane_field,
        limit_currents,
        load_rig_config,
        rig_config_from_dict,
    )
    from amscr_ros.rig.driver import CoilDriver, DriverMode, DriverState, Transition
    from amscr_ros.rig.driver_link import DriverLink
    from amscr_ros.rig.experiment import Experiment, Segment, load_experiment
    from amscr_ros.rig.plant import PlantState, RobotPlant
    from amscr_ros.rig.robot_config import known_robots, load_robot
    from amscr_ros.rig.scene import Scene, known_effects, load_scene, register_effect

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals(), __all__)
