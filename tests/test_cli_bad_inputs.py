"""Every bad input of issue 14 through the ``jaxcable`` command, in-process: exit code 2, exactly one stderr
line that starts ``jaxcable: error:`` and names the parameter, no traceback, nothing printed on stdout,
and no file left anywhere under the working folder.  Each is refused before anything is computed: every
compiled entry point of jaxcable is replaced by one that fails the test, so the table compiles nothing."""

import os

import pytest

_NON_UTF8 = b"\xff\xfetension_n,measured_hz\n350,5.3\n"
_MC = b'study = "monte_carlo"\n[monte_carlo]\nsamples = 10\n'
_TENSION = b'[parameters.tension_n]\ndistribution = "normal"\nmean = 350.0\nstd = 7.0\n'

# (name, argv with {in} for the input folder, input files {name: bytes}, a substring of the message)
CASES = [
    # outputs that cannot be written, refused before computing
    ("plot folder missing", ["modes", "--plot", "{in}/nope/x.png"], {}, "--plot="),
    ("plot is a folder", ["modes", "--plot", "{in}"], {}, "is a folder"),
    ("csv is a folder", ["simulate", "--csv", "{in}"], {}, "--csv="),
    ("out is a file", ["sweep", "{in}/s.toml", "--out", "{in}/s.toml"], {"s.toml": b'study = "tension_sweep"\n'},
     "--out="),
    ("calibrate out is a file", ["calibrate", "--out", "{in}/f"], {"f": b""}, "--out="),
    ("sweep output name is a folder", ["sweep", "{in}/s.toml", "--out", "{in}"],
     {"s.toml": b'study = "tension_sweep"\nname = "d"\n', "d.csv/x": b""}, "out='{in}/d.csv' is invalid"),
    # sizes nobody bounded: estimated before compiling (limit 1 GB, see the fixture)
    ("simulate duration", ["simulate", "--duration", "1e6"], {}, "--duration=1000000.0"),
    ("simulate sample rate", ["simulate", "--sample-rate", "1e9"], {}, "--sample-rate=1000000000.0"),
    ("modaltest duration", ["modaltest", "--duration", "1e5"], {}, "--duration=100000.0"),
    ("modes segments", ["modes", "--segments", "200000", "--count", "3"], {}, "--segments=200000"),
    ("calibration segments", ["calibrate", "{in}/c.toml"],
     {"c.toml": b'study = "calibration"\nsegment_count = 100000\n'}, "segment_count=100000"),
    ("sweep size", ["sweep", "{in}/s.toml"],
     {"s.toml": b'study = "tension_sweep"\n[sweep]\ntension_n = {start = 50.0, stop = 500.0, count = 1000000}\n'},
     "max_configurations"),
    ("sweep size flag", ["sweep", "{in}/s.toml", "--max-configurations", "10"],
     {"s.toml": b'study = "tension_sweep"\n[sweep]\ntension_n = {start = 50.0, stop = 500.0, count = 11}\n'},
     "max_configurations = 10"),
    ("max configurations zero", ["sweep", "{in}/s.toml", "--max-configurations", "0"],
     {"s.toml": b'study = "tension_sweep"\n'}, "--max-configurations=0"),
    ("pulse longer than the record", ["simulate", "--pulse-duration", "1e3"], {}, "pulse"),
    # directions (issue 12): zero length, unknown, malformed, out of the plane of the planar model
    ("hammer direction zero", ["simulate", "--model", "3d", "--hammer-direction", "0,0,0"], {},
     "--hammer-direction=(0.0, 0.0, 0.0) is invalid"),
    ("hammer direction unknown", ["simulate", "--hammer-direction", "sideways"], {},
     "--hammer-direction='sideways' is invalid"),
    ("hammer direction malformed", ["simulate", "--hammer-direction", "1,x,0"], {}, "--hammer-direction='1,x,0'"),
    ("sensor direction zero", ["modaltest", "--model", "3d", "--sensor-direction", "0,0,0"], {},
     "--sensor-direction=(0.0, 0.0, 0.0) is invalid"),
    ("horizontal hammer on the planar model", ["simulate", "--hammer-direction", "horizontal"], {},
     "is invalid for the planar model"),
    ("horizontal sensor on the planar model", ["simulate", "--sensor-direction", "horizontal"], {},
     "sensor_directions=((0.0, 0.0, 1.0),) is invalid for the planar model"),
    ("one segment", ["simulate", "--segments", "1"], {}, "--segments=1 is invalid"),
    # files that are not UTF-8, or malformed
    ("study not UTF-8", ["sweep", "{in}/s.toml"], {"s.toml": b"\xff\xfe"}, "must be UTF-8"),
    ("cable file not UTF-8", ["modes", "--cable", "{in}/c.cable.toml"], {"c.cable.toml": b"\xff"}, "must be UTF-8"),
    ("data not UTF-8", ["calibrate", "--data", "{in}/m.csv"], {"m.csv": _NON_UTF8}, "must be UTF-8"),
    ("data extra field", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz\n350,5.3\n350,10.2,99\n"}, "line 3 has 3 fields, the header has 2"),
    ("data short row", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz,mode\n350,5.3,1\n350,10.2\n"}, "line 3 has 2 fields"),
    ("data duplicate rows", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz\n350,5.3\n350,10.2\n350,5.3\n"}, "records 1 and 3"),
    ("data duplicate ranks", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz,mode\n350,5.3,1\n350,10.2,1\n"}, "both mode 1"),
    # TOML values of the wrong type
    ("weights not a table", ["calibrate", "{in}/c.toml"], {"c.toml": b'study = "calibration"\nweights = 3\n'},
     "weights=3"),
    ("weight not a number", ["calibrate", "{in}/c.toml"],
     {"c.toml": b'study = "calibration"\n[weights]\nfrequency = "x"\n'}, "weights.frequency='x'"),
    ("cable field not a number", ["sweep", "{in}/s.toml"],
     {"s.toml": b'study = "tension_sweep"\n[cable]\nspan_m = "abc"\n'}, "cable.span_m='abc'"),
    # study names: plain file names
    ("name with a folder", ["sweep", "{in}/s.toml"], {"s.toml": b'study = "tension_sweep"\nname = "sub/x"\n'},
     "name='sub/x'"),
    ("name escaping", ["sweep", "{in}/s.toml"], {"s.toml": b'study = "tension_sweep"\nname = "../escaped"\n'},
     "name='../escaped'"),
    ("name empty", ["sweep", "{in}/s.toml"], {"s.toml": b'study = "tension_sweep"\nname = ""\n'}, "name=''"),
    ("name a number", ["sweep", "{in}/s.toml"], {"s.toml": b'study = "tension_sweep"\nname = 5\n'}, "name=5"),
    # physically absurd but finite values, named
    ("EA beyond any material", ["modes", "--ea", "1e300"], {}, "--ea=1e+300"),
    ("EI beyond any material", ["modes", "--ei", "1e12"], {}, "--ei=1000000000000.0"),
    ("axial damper beyond any material", ["modes", "--axial-damping", "1e12"], {}, "--axial-damping="),
    ("study damper beyond any material", ["sweep", "{in}/s.toml"],
     {"s.toml": b'study = "tension_sweep"\n[cable]\naxial_damping_n_s = 1e300\n'}, "cable.axial_damping_n_s="),
    ("cable file beyond any material", ["modes", "--cable", "{in}/c.cable.toml"],
     {"c.cable.toml": b'format = "jaxcable-cable/1"\n[cable]\naxial_stiffness_n = 1e300\n'},
     "cable.axial_stiffness_n="),
    ("hammer beyond the elastic range", ["simulate", "--peak", "1e12"], {}, "--peak=1000000000000.0"),
    ("impulse beyond the elastic range", ["simulate", "--impulse", "1e9"], {}, "--impulse="),
    ("weight beyond the elastic range", ["simulate", "--release-mass", "1e6"], {}, "--release-mass=1000000.0"),
    # Monte Carlo study files
    ("mc unknown distribution", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b'[parameters.tension_n]\ndistribution = "cauchy"\n'},
     "parameters.tension_n.distribution='cauchy'"),
    ("mc negative std", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b'[parameters.tension_n]\ndistribution = "normal"\nmean = 350.0\nstd = -1.0\n'},
     "parameters.tension_n.std=-1.0"),
    ("mc bounds reversed", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b'[parameters.bending_stiffness_n_m2]\ndistribution = "uniform"\nlow = 0.6\nhigh = 0.4\n'},
     "parameters.bending_stiffness_n_m2.low=0.6"),
    ("mc zero samples", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC.replace(b"samples = 10", b"samples = 0") + _TENSION}, "monte_carlo.samples=0"),
    ("mc no samples", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC.replace(b"samples = 10\n", b"") + _TENSION}, "monte_carlo.samples is missing"),
    ("mc negative values", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b'[parameters.axial_stiffness_n]\ndistribution = "normal"\nmean = 1e5\nstd = 5e4\n'},
     "parameters.axial_stiffness_n is invalid"),
    ("mc unknown parameter", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b'[parameters.colour]\ndistribution = "uniform"\nlow = 0.0\nhigh = 1.0\n'},
     "parameters.colour is an unknown key"),
    ("mc no parameters", ["sweep", "{in}/m.toml"], {"m.toml": _MC}, "parameters is missing"),
    ("mc workers zero", ["sweep", "{in}/m.toml", "--workers", "0"], {"m.toml": _MC + _TENSION}, "--workers=0"),
    ("mc workers and scheduler", ["sweep", "{in}/m.toml", "--workers", "2", "--scheduler", "tcp://x:1"],
     {"m.toml": _MC + _TENSION}, "not both"),
    ("workers for a tension sweep", ["sweep", "{in}/s.toml", "--workers", "2"],
     {"s.toml": b'study = "tension_sweep"\n'}, "--workers / --scheduler are invalid for study = 'tension_sweep'"),
    # values the parser already refuses (kept closed)
    ("negative tension", ["modes", "--tension", "-5"], {}, "--tension=-5.0"),
    ("tension not a number", ["modes", "--tension", "abc"], {}, "--tension"),
    ("count zero", ["modes", "--count", "0"], {}, "--count=0"),
    ("unknown cable", ["modes", "--cable", "nosuch"], {}, "--cable='nosuch'"),
    ("nan ea", ["modes", "--ea", "nan"], {}, "--ea=nan"),
    # issue 44: the hard trial's inputs
    ("negative ea in exponent notation", ["modes", "--ea", "-1e5"], {}, "--ea=-100000.0 is invalid"),
    ("negative infinite tension", ["modes", "--tension", "-inf"], {}, "--tension=-inf is invalid"),
    ("segments beyond any integer type", ["modes", "--segments", "99999999999999999999"], {},
     "--segments=99999999999999999999 is invalid"),
    ("tension beyond the elastic range", ["modes", "--tension", "1e300"], {}, "--tension=1e+300"),
    ("plot onto a device", ["modes", "--plot", "/dev/full"], {}, "--plot='/dev/full' is invalid: it exists and is not"),
    ("csv onto a device", ["simulate", "--csv", "/dev/null"], {}, "--csv='/dev/null' is invalid"),
    ("cable file a device", ["modes", "--cable", "/dev/zero"], {},
     "--cable='/dev/zero' is invalid: it is not a regular"),
    ("study a device", ["sweep", "/dev/zero"], {}, "study='/dev/zero' is invalid: it is not a regular"),
    ("data a device", ["calibrate", "--data", "/dev/zero"], {}, "data='/dev/zero' is invalid: it is not a regular"),
    ("data too large", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz\n" + b"350,5.3\n" * 700_000}, "more than the 4,194,304 such a file may have"),
    ("cable file a folder", ["modes", "--cable", "{in}"], {}, "is invalid: it is a folder"),
    ("pulse duration zero", ["simulate", "--pulse-duration", "0"], {}, "--pulse-duration=0.0 is invalid"),
    ("record duration zero", ["simulate", "--duration", "0"], {}, "--duration=0.0 is invalid"),
    ("hammer off the cable", ["simulate", "--hammer-position", "78"], {}, "--hammer-position=78.0 is invalid"),
    ("hammer segment off the chain", ["simulate", "--hammer-segment", "99"], {}, "--hammer-segment=99 is invalid"),
    ("sensor off the cable", ["simulate", "--sensor", "99"], {}, "--sensor=99.0 is invalid"),
    ("release mass negative", ["simulate", "--release-mass", "-1"], {}, "--release-mass=-1.0 is invalid"),
    ("sample rate zero", ["simulate", "--sample-rate", "0"], {}, "--sample-rate=0.0 is invalid"),
    ("band reversed", ["modaltest", "--band", "5", "1"], {}, "--band=(5.0, 1.0) is invalid"),
    ("mc seed beyond uint32", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b"seed = 9223372036854775807\n" + _TENSION}, "monte_carlo.seed=9223372036854775807"),
    ("mc segment count huge", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b"segment_count = 1000000000\n" + _TENSION}, "monte_carlo.segment_count=1000000000"),
    ("mc tension below half the weight", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b'[parameters.tension_n]\ndistribution = "uniform"\nlow = 1.0\nhigh = 350.0\n'},
     "parameters.tension_n (lowest 1 N) cannot be reached"),
    ("mc parameter a string", ["sweep", "{in}/m.toml"], {"m.toml": _MC + b'[parameters]\ndensity_kg_m3 = "abc"\n'},
     "parameters.density_kg_m3='abc' is invalid"),
    ("mc distribution bound a string", ["sweep", "{in}/m.toml"],
     {"m.toml": _MC + b'[parameters.density_kg_m3]\ndistribution = "uniform"\nlow = "abc"\nhigh = 8000.0\n'},
     "parameters.density_kg_m3.low='abc' is invalid"),
    ("mc scheduler not a url", ["sweep", "{in}/m.toml", "--scheduler", "not a url"], {"m.toml": _MC + _TENSION},
     "--scheduler='not a url' is invalid"),
    ("data damping in percent", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz,measured_damping_ratio\n350,5.3,0.88\n"}, "a value in percent?"),
    ("data frequency absurd", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz\n350,1e300\n"}, "measured_hz=1e+300 is invalid"),
    ("data rank negative", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz,mode\n350,5.3,-1\n"}, "mode=-1.0 is invalid"),
    ("data rank fractional", ["calibrate", "--data", "{in}/m.csv"],
     {"m.csv": b"tension_n,measured_hz,mode\n350,5.3,1.5\n"}, "mode=1.5 is invalid"),
    ("support malformed", ["modes", "--support", "right.q=1"], {}, "--support='right.q=1' is invalid"),
    ("support side unknown", ["modes", "--support", "up.z=1"], {}, "SIDE is left or right"),
    ("support without a value", ["modes", "--support", "right.z"], {}, "give SIDE.DOF=VALUE"),
    ("support stiffness negative", ["modes", "--support", "right.z=-5"], {}, "--support=right.z=-5.0 is invalid"),
    ("cable tension negative", ["modes", "--cable-tension", "-3"], {}, "--cable-tension=-3.0 is invalid"),
    ("reading and cable tension", ["simulate", "--tension", "300", "--cable-tension", "3"], {}, "not both"),
    ("wind too strong for the tension", ["modes", "--wind", "300"], {}, "with --wind=300.0 N/m"),
    ("stall guard value", ["modes", "--count", "2"], {}, "JAXCABLE_STALL_S='soon' is invalid"),
    ("mc scheduler not answering", ["sweep", "{in}/m.toml", "--scheduler", "tcp://127.0.0.1:1"],
     {"m.toml": _MC + _TENSION}, "--scheduler='tcp://127.0.0.1:1' is invalid: no Dask scheduler answered"),
    ("convergence count huge", ["sweep", "{in}/c.toml"],
     {"c.toml": b'study = "convergence"\n[convergence]\nsegment_counts = [5, 10, 100000000]\n'},
     "segment_counts=100000000 is invalid"),
]


@pytest.fixture
def workdir(tmp_path, monkeypatch, no_computation, request):
    """An empty working folder (the command's default output folder) and a separate input folder."""
    work, inputs = tmp_path / "work", tmp_path / "inputs"
    work.mkdir()
    inputs.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("JAXCABLE_MEMORY_LIMIT_BYTES", "1e9")
    monkeypatch.setenv("JAXCABLE_STALL_S", "soon" if "stall guard" in request.node.name else "600")
    return work, inputs


def _listing(folder):
    return sorted(os.path.relpath(os.path.join(root, name), folder)
                  for root, dirs, files in os.walk(folder) for name in dirs + files)


@pytest.mark.parametrize("name, argv, files, message", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_written(name, argv, files, message, workdir, cli):
    work, inputs = workdir
    for relative, content in files.items():
        (inputs / relative).parent.mkdir(parents=True, exist_ok=True)
        (inputs / relative).write_bytes(content)
    before = _listing(inputs)
    code, out, err = cli(*[a.replace("{in}", str(inputs)) for a in argv])
    assert code == 2, (err, out)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jaxcable: error:") and "Traceback" not in err, err
    assert message.replace("{in}", str(inputs)) in lines[0], lines[0]
    assert out == ""
    assert _listing(work) == [] and _listing(inputs) == before


def test_a_byte_order_mark_is_accepted(tmp_path):
    import jaxcable as jc

    path = tmp_path / "m.csv"
    path.write_bytes("tension_n,measured_hz\n350,5.3\n".encode("utf-8-sig"))
    data = jc.load_modal_data(path)
    assert data.tension_n.tolist() == [350.0] and data.measured_hz.tolist() == [5.3]


@pytest.mark.slow  # its own program (~25 s of compiling on a 2-core machine); test_modal checks one per mode
def test_overdamped_modes_are_reported_per_mode_with_exit_1(cli):
    """`modes --mass-damping 1e6` (zeta = alpha / 2 omega ~ 1e4): every mode asked for comes back, marked
    overdamped with its reason, counted, warned about, and the exit code is 1 (it used to be 0 with
    ``"modes": []``)."""
    import json

    code, out, err = cli("modes", "--tension", "200", "--segments", "8", "--count", "2", "--mass-damping", "1e6",
                         "--json")
    assert code == 1
    result = json.loads(out)
    modes = result["results"][0]["modes"]
    assert [m["status"] for m in modes] == ["overdamped", "overdamped"] and all("at least 1" in m["reason"]
                                                                                 for m in modes)
    assert result["unresolved_modes"] == 2 and result["failed"] == 0
    assert err.strip().splitlines() == ["jaxcable: warning: at --tension=200 N 2 of the 2 modes asked for have no "
                                        "values (see each mode's reason)"]
