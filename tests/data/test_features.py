from topicutils.data.features import (
    AGGREGATED_COLUMNS,
    FEATURE_COLUMNS,
    SEQUENCE_SIGNALS,
    feature_set,
    feature_table,
    sequence_signal,
)


def test_feature_table_splits_every_name():
    table = feature_table()
    assert len(table) == 88 and table.index.is_unique
    assert table["source"].value_counts().to_dict() == {"kinect": 72, "acoustic": 16}
    assert table.loc["kinect_head_to_robot_grad_listeners_after"].to_dict() == dict(
        modality="head", signal="head_to_robot", stat="mean", role="listeners", window="after", kind="grad",
        source="kinect")
    assert table.loc["acoustic_energy_std_before"][["signal", "stat", "window"]].tolist() == ["energy", "std", "before"]
    assert table.loc["acoustic_duration", "window"] == "utterance"
    assert table.groupby("modality").size().to_dict() == {"acoustic": 16, "body": 16, "hands": 48, "head": 8}


def test_schema_matches_the_files_header(real_data):
    header = next(iter((real_data / "aggregated-features").glob("*.csv"))).read_text().splitlines()[0].split(",")
    assert sorted(header) == sorted(AGGREGATED_COLUMNS)


def test_feature_sets_partition_the_features():
    acoustic, kinect = feature_set("acoustic"), feature_set("kinect")
    assert sorted(acoustic + kinect) == sorted(feature_set("all")) == sorted(FEATURE_COLUMNS)


def test_every_aggregated_feature_but_duration_maps_to_a_sequential_signal():
    mapped = {c: sequence_signal(c) for c in FEATURE_COLUMNS}
    assert [c for c, s in mapped.items() if s is None] == ["acoustic_duration"]
    assert set(mapped.values()) - {None} == set(SEQUENCE_SIGNALS)
    assert mapped["kinect_left_hand_z_grad_speaker_after"] == "kinect_left_hand_z_grad_speaker"
