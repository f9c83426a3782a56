import numpy as np
import pandas as pd
import pytest
from sklearn.base import clone

from topicutils.data.sequences import sequence_column
from topicutils.protocol.preprocessing import ParticipantScaler, SequenceScaler, make_preprocessor, preprocessing_stages

from conftest import synthetic_utterances


def _frame():
    rng = np.random.default_rng(1)
    n = 200
    who = np.repeat(["a", "b", "c", "d"], n // 4)
    offset = pd.Series(who).map({"a": 0, "b": 10, "c": -5, "d": 3}).to_numpy()
    return pd.DataFrame({"x": rng.normal(size=n) * 2 + offset, "noise": rng.normal(scale=1e-8, size=n),
                         "participant": who})


def test_each_training_participant_is_standardised():
    frame = _frame()
    scaled = ParticipantScaler().fit_transform(frame)
    stats = scaled.groupby(frame["participant"])["x"].agg(["mean", lambda s: s.std(ddof=0)])
    np.testing.assert_allclose(stats.iloc[:, 0], 0, atol=1e-12)
    np.testing.assert_allclose(stats.iloc[:, 1], 1, atol=1e-12)


def test_statistics_come_from_training_rows_only():
    frame = _frame()
    train, test = frame.iloc[::2], frame.iloc[1::2]
    scaler = ParticipantScaler().fit(train)
    expected = train.groupby("participant")["x"].mean()
    pd.testing.assert_series_equal(scaler.participant_mean_["x"], expected, check_names=False)
    moved = test.assign(x=test["x"] + 1000)  # changing evaluated rows changes nothing fitted
    out = scaler.transform(moved)
    np.testing.assert_allclose(out["x"], (moved["x"] - expected.reindex(moved["participant"]).to_numpy())
                               / train.groupby("participant")["x"].std(ddof=0).reindex(moved["participant"]).to_numpy())


def test_unseen_participants_global_or_own():
    frame = _frame()
    train, new = frame[frame["participant"] != "d"], frame[frame["participant"] == "d"]
    global_ = ParticipantScaler(unseen="global").fit(train).transform(new)
    np.testing.assert_allclose(global_["x"], (new["x"] - train["x"].mean()) / train["x"].std(ddof=0))
    own = ParticipantScaler(unseen="own").fit(train).transform(new)
    assert own["x"].mean() == pytest.approx(0, abs=1e-12) and own["x"].std(ddof=0) == pytest.approx(1)


def test_a_participant_without_a_spread_or_without_an_id_falls_back_to_the_overall_statistics():
    frame = _frame()
    train = pd.concat([frame, pd.DataFrame({"x": [7.0], "noise": [0.0], "participant": ["solo"]})], ignore_index=True)
    scaler = ParticipantScaler(unseen="own").fit(train)
    overall_mean, overall_std = train["x"].mean(), train["x"].std(ddof=0)
    probe = pd.DataFrame({"x": [9.0, 9.0, 9.0], "noise": [0.0] * 3, "participant": ["solo", None, "a"]})
    out = scaler.transform(probe)["x"].to_numpy()
    a = train.loc[train["participant"] == "a", "x"]
    np.testing.assert_allclose(out, [(9 - 7) / overall_std,  # one row: its own mean, the overall spread
                                     (9 - overall_mean) / overall_std,  # no participant: the overall statistics
                                     (9 - a.mean()) / a.std(ddof=0)])


def test_near_constant_columns_are_zeroed_unless_asked():
    frame = _frame()
    assert (ParticipantScaler().fit_transform(frame)["noise"] == 0).all()
    kept = ParticipantScaler(min_std=None).fit_transform(frame)["noise"]
    assert kept.std(ddof=0) == pytest.approx(1, rel=1e-6)  # the blow-up the default avoids


def test_bad_input_is_explained():
    with pytest.raises(ValueError, match="'participant' column"):
        ParticipantScaler().fit(pd.DataFrame({"x": [1.0]}))
    with pytest.raises(ValueError, match="unseen must be"):
        ParticipantScaler(unseen="maybe").fit(_frame())


def test_full_preprocessing_scales_training_rows_to_unit_interval_and_fills_gaps():
    table = synthetic_utterances()
    columns = [c for c in table.columns if c.startswith(("acoustic", "kinect"))]
    table.loc[3, columns[0]] = np.nan
    prepared = make_preprocessor(columns).fit_transform(table[columns + ["participant"]])
    assert prepared.shape == (len(table), len(columns)) and not prepared.isna().any().any()
    assert prepared.min().min() == pytest.approx(-1) and prepared.max().max() == pytest.approx(1)
    assert list(preprocessing_stages(table[columns + ["participant"]], columns)) == [
        "raw", "z-score per participant", "min–max to [−1, 1]"]


def test_scaler_follows_scikit_learn_conventions():
    scaler = ParticipantScaler(columns=["x"], unseen="own", min_std=None)
    assert clone(scaler).get_params() == scaler.get_params()
    fitted = scaler.fit(_frame())
    assert list(fitted.get_feature_names_out()) == ["x"]


def test_context_rows_count_in_the_statistics_and_are_not_returned():
    frame = _frame()
    fitted, context = frame.iloc[::4], frame.drop(index=frame.index[::4])
    scaler = ParticipantScaler(context=context).fit(fitted)
    pd.testing.assert_series_equal(scaler.participant_mean_["x"], frame.groupby("participant")["x"].mean(),
                                   check_names=False)
    assert len(scaler.transform(fitted)) == len(fitted)
    with pytest.raises(ValueError, match="context rows lack the columns \\['x'\\]"):
        ParticipantScaler(context=context.drop(columns="x")).fit(fitted)


def test_unseen_participants_own_statistics_can_come_from_all_their_rows():
    frame = _frame()
    train, new = frame[frame["participant"] != "d"], frame[frame["participant"] == "d"]
    evaluated = new.iloc[:10]  # e.g. a class-balanced share of the holdout participant's rows
    out = ParticipantScaler(unseen_rows=new).fit(train).transform(evaluated)
    np.testing.assert_allclose(out["x"], (evaluated["x"] - new["x"].mean()) / new["x"].std(ddof=0))
    alone = ParticipantScaler().fit(train).transform(evaluated)  # without them: the evaluated rows' own
    assert alone["x"].mean() == pytest.approx(0, abs=1e-12) and not np.allclose(alone["x"], out["x"])


def test_unseen_as_switches_every_scaler_of_a_fitted_pipeline_and_restores_it():
    from topicutils.protocol.preprocessing import participant_scalers, unseen_as
    frame = _frame()
    train, new = frame[frame["participant"] != "d"], frame[frame["participant"] == "d"]
    pipe = make_preprocessor(["x"]).fit(train)
    own = pipe.transform(new)
    with unseen_as([pipe], "global"):
        assert [s.unseen for s in participant_scalers(pipe)] == ["global"]
        global_ = pipe.transform(new)
    assert [s.unseen for s in participant_scalers(pipe)] == ["own"]
    assert not np.allclose(own["x"], global_["x"])
    np.testing.assert_allclose(pipe.transform(new)["x"], own["x"])


def test_a_clone_shares_the_rows_a_scaler_reads_and_a_fitted_sequence_scaler_keeps_only_their_statistics():
    frame = _frame()
    fitted, context = frame.iloc[::4], frame.drop(index=frame.index[::4])
    scaler = ParticipantScaler(columns=["x", "noise"], context=context, unseen_rows=fitted)
    copy = clone(scaler)
    assert copy.context is context and copy.unseen_rows is fitted  # the same rows, read only
    assert copy.columns == scaler.columns and copy.columns is not scaler.columns  # settings are copied, as usual
    alone = ParticipantScaler(columns=["x", "noise"], context=context.copy(), unseen_rows=fitted.copy())
    pd.testing.assert_frame_equal(copy.fit(fitted).transform(frame), alone.fit(fitted).transform(frame))
    wide = pd.DataFrame({sequence_column("x", t): frame["x"].to_numpy() + t for t in range(3)}
                        | {"participant": frame["participant"]})
    sequences = SequenceScaler(n_steps=3, context=wide.iloc[1::2]).fit(wide.iloc[::2])
    inner = sequences.preprocessor_.named_steps["zscore"]
    assert inner.context is None and inner.unseen_rows is None and sequences.context is not None
    expected = SequenceScaler(n_steps=3, context=wide.iloc[1::2]).fit(wide.iloc[::2]).transform(wide)
    pd.testing.assert_frame_equal(clone(sequences).fit(wide.iloc[::2]).transform(wide), expected)


def test_the_state_is_not_scored_by_a_held_out_participants_own_rows():
    """With ``unseen="own"`` a held-out participant is z-scored by their own rows, later
    ones included; the discussion's state must not be, or it would tell the future (the
    session's length). The preprocessing leaves it as it is, then min–max scales it."""
    from topicutils.protocol.preprocessing import preprocessing_steps

    frame = _frame().assign(state_session_seconds=np.arange(200.0), state_topic_index=np.arange(200) // 20)
    columns = ["x", "state_session_seconds", "state_topic_index"]
    train, held = frame[frame["participant"] != "d"], frame[frame["participant"] == "d"]
    early, later = held.index[:10], held.index[10:]
    future = held.copy()  # the session goes on longer, with other values
    future.loc[later, ["x", "state_session_seconds"]] += 100.0
    for steps in ([("zscore", ParticipantScaler(columns=columns))], preprocessing_steps(columns)):
        zscore = steps[0][1].fit(train)
        now, then = zscore.transform(held).loc[early], zscore.transform(future).loc[early]
        assert not np.allclose(now["x"], then["x"])  # the 88 features: their own statistics look ahead
        moved = not np.allclose(now["state_session_seconds"], then["state_session_seconds"])
        assert moved == (steps[0][1].unscaled is None)  # the state: only a scaler told to z-score it looks ahead
    np.testing.assert_array_equal(now[["state_session_seconds", "state_topic_index"]],  # the preprocessing's
                                  held.loc[early, ["state_session_seconds", "state_topic_index"]])


def test_a_kept_model_lets_go_of_the_rows_its_scalers_read_and_transforms_as_before(tmp_path):
    import joblib
    from imblearn.pipeline import Pipeline

    from topicutils.protocol.preprocessing import without_rows

    frame = _frame()
    wide = pd.DataFrame({sequence_column("x", t): frame["x"].to_numpy() + t for t in range(3)}
                        | {"participant": frame["participant"]})
    rows = pd.concat([wide] * 50, ignore_index=True)  # the rows a step-2 scaler is given: many
    fitted = Pipeline([("scale", SequenceScaler(n_steps=3, context=rows, unseen_rows=rows))]).fit(wide.iloc[::2])
    flat = make_preprocessor(["x"], context=frame.iloc[1::2], unseen_rows=frame).fit(frame.iloc[::2])
    before = fitted.transform(wide), flat.transform(frame)
    sizes = [joblib.dump(fitted, tmp_path / "with.joblib") and (tmp_path / "with.joblib").stat().st_size]
    assert without_rows(fitted) is fitted and without_rows(flat) is flat
    sizes.append(joblib.dump(fitted, tmp_path / "without.joblib") and (tmp_path / "without.joblib").stat().st_size)
    assert fitted.named_steps["scale"].context is None and flat.named_steps["zscore"].unseen_rows is None
    pd.testing.assert_frame_equal(fitted.transform(wide), before[0])
    pd.testing.assert_frame_equal(flat.transform(frame), before[1])
    assert sizes[1] < sizes[0] / 10
