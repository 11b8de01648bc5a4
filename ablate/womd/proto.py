"""WOMD's `Scenario` message (waymo_open_dataset/protos/scenario.proto and map.proto), the subset `ablate` reads:
every field it uses, with the published field numbers, types, labels and enums, built into message classes by the
`protobuf` package at import (no generated code, no protoc). Fields outside the subset (lidar, camera tokens) are
kept by protobuf as unknown fields and never decoded."""

from __future__ import annotations

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError

from ablate.womd.tfrecord import WomdError

PACKAGE = "waymo.open_dataset"
F = descriptor_pb2.FieldDescriptorProto
OPT, REP = F.LABEL_OPTIONAL, F.LABEL_REPEATED
DOUBLE, FLOAT, INT64, INT32, BOOL, STRING, MESSAGE, ENUM = (F.TYPE_DOUBLE, F.TYPE_FLOAT, F.TYPE_INT64, F.TYPE_INT32,
                                                           F.TYPE_BOOL, F.TYPE_STRING, F.TYPE_MESSAGE, F.TYPE_ENUM)

# message -> [(field, number, label, type, message or enum type, packed)]; nested enums as "Message.Enum"
MESSAGES: dict[str, list[tuple]] = {
    "ObjectState": [("center_x", 2, OPT, DOUBLE), ("center_y", 3, OPT, DOUBLE), ("center_z", 4, OPT, DOUBLE),
                    ("length", 5, OPT, FLOAT), ("width", 6, OPT, FLOAT), ("height", 7, OPT, FLOAT),
                    ("heading", 8, OPT, FLOAT), ("velocity_x", 9, OPT, FLOAT), ("velocity_y", 10, OPT, FLOAT),
                    ("valid", 11, OPT, BOOL)],
    "Track": [("id", 1, OPT, INT32), ("object_type", 2, OPT, ENUM, "Track.ObjectType"),
              ("states", 3, REP, MESSAGE, "ObjectState")],
    "DynamicMapState": [("lane_states", 1, REP, MESSAGE, "TrafficSignalLaneState")],
    "RequiredPrediction": [("track_index", 1, OPT, INT32), ("difficulty", 2, OPT, ENUM, "RequiredPrediction.DifficultyLevel")],
    "Scenario": [("scenario_id", 5, OPT, STRING), ("timestamps_seconds", 1, REP, DOUBLE),
                 ("current_time_index", 10, OPT, INT32), ("tracks", 2, REP, MESSAGE, "Track"),
                 ("dynamic_map_states", 7, REP, MESSAGE, "DynamicMapState"),
                 ("map_features", 8, REP, MESSAGE, "MapFeature"), ("sdc_track_index", 6, OPT, INT32),
                 ("objects_of_interest", 4, REP, INT32), ("tracks_to_predict", 11, REP, MESSAGE, "RequiredPrediction")],
    "TrafficSignalLaneState": [("lane", 1, OPT, INT64), ("state", 2, OPT, ENUM, "TrafficSignalLaneState.State"),
                               ("stop_point", 3, OPT, MESSAGE, "MapPoint")],
    "MapFeature": [("id", 1, OPT, INT64), ("lane", 3, OPT, MESSAGE, "LaneCenter"), ("road_line", 4, OPT, MESSAGE, "RoadLine"),
                   ("road_edge", 5, OPT, MESSAGE, "RoadEdge"), ("stop_sign", 7, OPT, MESSAGE, "StopSign"),
                   ("crosswalk", 8, OPT, MESSAGE, "Crosswalk"), ("speed_bump", 9, OPT, MESSAGE, "SpeedBump"),
                   ("driveway", 10, OPT, MESSAGE, "Driveway")],
    "MapPoint": [("x", 1, OPT, DOUBLE), ("y", 2, OPT, DOUBLE), ("z", 3, OPT, DOUBLE)],
    "BoundarySegment": [("lane_start_index", 1, OPT, INT32), ("lane_end_index", 2, OPT, INT32),
                        ("boundary_feature_id", 3, OPT, INT64), ("boundary_type", 4, OPT, ENUM, "RoadLine.RoadLineType")],
    "LaneNeighbor": [("feature_id", 1, OPT, INT64), ("self_start_index", 2, OPT, INT32), ("self_end_index", 3, OPT, INT32),
                     ("neighbor_start_index", 4, OPT, INT32), ("neighbor_end_index", 5, OPT, INT32),
                     ("boundaries", 6, REP, MESSAGE, "BoundarySegment")],
    "LaneCenter": [("speed_limit_mph", 1, OPT, DOUBLE), ("type", 2, OPT, ENUM, "LaneCenter.LaneType"),
                   ("interpolating", 3, OPT, BOOL), ("polyline", 8, REP, MESSAGE, "MapPoint"),
                   ("entry_lanes", 9, REP, INT64, None, True), ("exit_lanes", 10, REP, INT64, None, True),
                   ("left_boundaries", 13, REP, MESSAGE, "BoundarySegment"),
                   ("right_boundaries", 14, REP, MESSAGE, "BoundarySegment"),
                   ("left_neighbors", 11, REP, MESSAGE, "LaneNeighbor"), ("right_neighbors", 12, REP, MESSAGE, "LaneNeighbor")],
    "RoadEdge": [("type", 1, OPT, ENUM, "RoadEdge.RoadEdgeType"), ("polyline", 2, REP, MESSAGE, "MapPoint")],
    "RoadLine": [("type", 1, OPT, ENUM, "RoadLine.RoadLineType"), ("polyline", 2, REP, MESSAGE, "MapPoint")],
    "StopSign": [("lane", 1, REP, INT64), ("position", 2, OPT, MESSAGE, "MapPoint")],
    "Crosswalk": [("polygon", 1, REP, MESSAGE, "MapPoint")],
    "SpeedBump": [("polygon", 1, REP, MESSAGE, "MapPoint")],
    "Driveway": [("polygon", 1, REP, MESSAGE, "MapPoint")],
}
ENUMS: dict[str, list[str]] = {
    "Track.ObjectType": ["TYPE_UNSET", "TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST", "TYPE_OTHER"],
    "RequiredPrediction.DifficultyLevel": ["NONE", "LEVEL_1", "LEVEL_2"],
    "TrafficSignalLaneState.State": ["LANE_STATE_UNKNOWN", "LANE_STATE_ARROW_STOP", "LANE_STATE_ARROW_CAUTION",
                                     "LANE_STATE_ARROW_GO", "LANE_STATE_STOP", "LANE_STATE_CAUTION", "LANE_STATE_GO",
                                     "LANE_STATE_FLASHING_STOP", "LANE_STATE_FLASHING_CAUTION"],
    "LaneCenter.LaneType": ["TYPE_UNDEFINED", "TYPE_FREEWAY", "TYPE_SURFACE_STREET", "TYPE_BIKE_LANE"],
    "RoadEdge.RoadEdgeType": ["TYPE_UNKNOWN", "TYPE_ROAD_EDGE_BOUNDARY", "TYPE_ROAD_EDGE_MEDIAN"],
    "RoadLine.RoadLineType": ["TYPE_UNKNOWN", "TYPE_BROKEN_SINGLE_WHITE", "TYPE_SOLID_SINGLE_WHITE",
                              "TYPE_SOLID_DOUBLE_WHITE", "TYPE_BROKEN_SINGLE_YELLOW", "TYPE_BROKEN_DOUBLE_YELLOW",
                              "TYPE_SOLID_SINGLE_YELLOW", "TYPE_SOLID_DOUBLE_YELLOW", "TYPE_PASSING_DOUBLE_YELLOW"],
}
ONEOF = {"MapFeature": ("feature_data", {"lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump", "driveway"})}


def _file() -> descriptor_pb2.FileDescriptorProto:
    fd = descriptor_pb2.FileDescriptorProto(name="ablate/womd/scenario_subset.proto", package=PACKAGE, syntax="proto2")
    for name, fields in MESSAGES.items():
        m = fd.message_type.add(name=name)
        for enum, values in ENUMS.items():
            owner, _, short = enum.partition(".")
            if owner == name:
                e = m.enum_type.add(name=short)
                for number, value in enumerate(values):
                    e.value.add(name=value, number=number)
        oneof = ONEOF.get(name)
        if oneof:
            m.oneof_decl.add(name=oneof[0])
        for field, number, label, kind, *rest in fields:
            f = m.field.add(name=field, number=number, label=label, type=kind)
            if rest and rest[0]:
                f.type_name = f".{PACKAGE}.{rest[0]}"
            if len(rest) > 1 and rest[1]:
                f.options.packed = True
            if oneof and field in oneof[1]:
                f.oneof_index = 0
    return fd


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_file())
Scenario = message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"{PACKAGE}.Scenario"))


def classes() -> dict[str, type]:
    """Every message class of the subset by its name (the tests build scenarios with them)."""
    return {name: message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"{PACKAGE}.{name}")) for name in MESSAGES}


def parse(data: bytes, where: str):
    """A record's bytes as a Scenario; WomdError (naming `where`, the file and byte offset) if they are not one."""
    msg = Scenario()
    try:
        msg.ParseFromString(data)
    except DecodeError as err:
        raise WomdError(f"{where}: not a Scenario ({err}); is this a WOMD scenario shard (uncompressed/scenario/...)?") from None
    if not msg.timestamps_seconds or not msg.tracks or not msg.HasField("scenario_id"):
        raise WomdError(f"{where}: not a Scenario (no scenario_id, timestamps or tracks); is this a WOMD scenario shard "
                        "(uncompressed/scenario/...), not a tf.Example one?")
    return msg
