"""The Waymo Open Motion Dataset as a data source beside the procedural world, without TensorFlow: TFRecord shards
read and checked record by record (`tfrecord`), `Scenario` messages decoded with the `protobuf` package from a
schema subset of our own written from the published one (`proto`)."""
