//! Issue 8, acceptance 4: every file of the bad-input corpus (`tests/corpus/`, plus the huge,
//! nested, cut and bit-flipped files made here) and every bad command line below gets a
//! non-zero exit and a one-line cause within 2 s.
//!
//! Each case runs the real binary, with the isolated instance's config wherever a transport
//! could be touched, and passes when all of these hold:
//!
//! - it exits by itself within [`LIMIT`] (else it is killed and the case fails);
//! - the exit status is a code, not a signal, and not 0;
//! - stderr holds no `panicked`;
//! - **one-line cause**: among the non-empty stderr lines there is exactly one cause line,
//!   starting with `<binary>: error: ` (clap's refusals are folded into the same form), and
//!   every other line is a log line (starting with a `YYYY-MM-DDTHH:MM:SS` stamp); anything
//!   else (a cause spread over several lines, a usage text, a stray message) fails the case;
//! - the cause line contains every expected word: the file (its name), key or value at fault.

use anyhow::{Context, Result, ensure};
use mti_tests::{Instance, bin};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long a refusal may take.
const LIMIT: Duration = Duration::from_secs(2);

/// How a run ended.
struct Outcome {
    /// The exit code; `None`: killed by a signal (or by us at the time limit).
    code: Option<i32>,
    timed_out: bool,
    elapsed: Duration,
    stdout: String,
    stderr: String,
}

/// Runs `program args` in `cwd` (stdin empty, no RUST_LOG), killing it at [`LIMIT`].
fn run(program: &str, args: &[OsString], cwd: &Path) -> Result<Outcome> {
    let out_dir = tempfile::tempdir()?;
    let (out_path, err_path) = (out_dir.path().join("out"), out_dir.path().join("err"));
    let start = Instant::now();
    let mut child = Command::new(bin(program))
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_LOG")
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path)?)
        .stderr(std::fs::File::create(&err_path)?)
        .spawn()
        .with_context(|| format!("starting {}", bin(program).display()))?;
    let (status, timed_out) = loop {
        if let Some(status) = child.try_wait()? {
            break (status, false);
        }
        if start.elapsed() >= LIMIT {
            let _ = child.kill();
            break (child.wait()?, true);
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let elapsed = start.elapsed();
    Ok(Outcome {
        code: status.code(),
        timed_out,
        elapsed,
        stdout: String::from_utf8_lossy(&std::fs::read(&out_path)?).into_owned(),
        stderr: String::from_utf8_lossy(&std::fs::read(&err_path)?).into_owned(),
    })
}

/// A `tracing` line: `2026-12-13T15:27:58.952099Z  INFO …`.
fn is_log_line(line: &str) -> bool {
    let b = line.as_bytes();
    b.len() > 20
        && b[..4].iter().all(u8::is_ascii_digit)
        && b[4] == b'-'
        && b[7] == b'-'
        && b[10] == b'T'
        && b[13] == b':'
}

/// The one cause line of a refusal, or what is wrong with stderr (see the module docs).
fn cause_line<'a>(program: &str, stderr: &'a str) -> Result<&'a str, String> {
    let ours = format!("{program}: error: ");
    let mut cause: Option<&str> = None;
    for line in stderr.lines().filter(|l| !l.trim().is_empty()) {
        if is_log_line(line) {
            continue;
        }
        if line.starts_with(&ours) {
            if let Some(first) = cause {
                return Err(format!("two cause lines: {first:?} and {line:?}"));
            }
            cause = Some(line);
            continue;
        }
        return Err(format!(
            "a line that is neither a log line nor the cause: {line:?}"
        ));
    }
    cause.ok_or_else(|| format!("no cause line `{ours}…`"))
}

/// Checks one refusal; returns what is wrong with it.
fn check_refusal(program: &str, o: &Outcome, needles: &[String]) -> Result<(), String> {
    if o.timed_out {
        return Err(format!("still running after {LIMIT:?}: killed"));
    }
    let Some(code) = o.code else {
        return Err("killed by a signal".to_owned());
    };
    if code == 0 {
        return Err("exit status 0".to_owned());
    }
    if o.stderr.contains("panicked") {
        return Err("panicked".to_owned());
    }
    let cause = cause_line(program, &o.stderr)?;
    let missing: Vec<&String> = needles
        .iter()
        .filter(|n| !cause.contains(n.as_str()))
        .collect();
    if !missing.is_empty() {
        return Err(format!("the cause {cause:?} does not name {missing:?}"));
    }
    Ok(())
}

/// One bad invocation.
struct Case {
    name: String,
    program: &'static str,
    args: Vec<OsString>,
    needles: Vec<String>,
}

fn case(name: &str, program: &'static str, args: &[&dyn AsRefOs], needles: &[&str]) -> Case {
    Case {
        name: name.to_owned(),
        program,
        args: args.iter().map(|a| a.os()).collect(),
        needles: needles.iter().map(|s| (*s).to_owned()).collect(),
    }
}

/// Arguments given as text or as paths.
trait AsRefOs {
    fn os(&self) -> OsString;
}
impl AsRefOs for &str {
    fn os(&self) -> OsString {
        (*self).into()
    }
}
impl AsRefOs for String {
    fn os(&self) -> OsString {
        self.into()
    }
}
impl AsRefOs for PathBuf {
    fn os(&self) -> OsString {
        self.into()
    }
}

/// Runs every case, then fails with the list of those that did not pass (so one run shows
/// them all).
fn run_all(cases: &[Case], cwd: &Path) -> Result<()> {
    let mut failures = Vec::new();
    let mut slowest = Duration::ZERO;
    for c in cases {
        let o = run(c.program, &c.args, cwd)?;
        slowest = slowest.max(o.elapsed);
        if let Err(why) = check_refusal(c.program, &o, &c.needles) {
            failures.push(format!(
                "{}: {} {:?}: {why}\n    exit {:?} after {:?}\n    stderr: {}",
                c.name,
                c.program,
                c.args,
                o.code,
                o.elapsed,
                o.stderr.trim_end().replace('\n', "\n            ")
            ));
        }
    }
    eprintln!("{} cases, slowest {slowest:?}", cases.len());
    ensure!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    Ok(())
}

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus")
}

/// Which tool reads a bad configuration file, without touching any transport even if it
/// accepted the file: `mti-driver show-config` (sections driver, transport), `mti-filter
/// offline` of a missing input (filter, client, transport), `mti eval --rate 0` (driver,
/// filter; its own refusal of `--rate` names neither the file nor the key).
#[derive(Clone, Copy)]
enum Probe {
    Driver,
    Filter,
    Eval,
}

const ALL: &[Probe] = &[Probe::Driver, Probe::Filter, Probe::Eval];
const DRIVER: &[Probe] = &[Probe::Driver, Probe::Eval];
const FILTER: &[Probe] = &[Probe::Filter, Probe::Eval];
const CLIENT: &[Probe] = &[Probe::Filter];
const TRANSPORT: &[Probe] = &[Probe::Driver, Probe::Filter];

/// The TOML corpus: file, the tools that must refuse it, what the cause must name (besides the
/// file's name).
const TOML_CORPUS: &[(&str, &[Probe], &[&str])] = &[
    (
        "syntax_unclosed_table.toml",
        ALL,
        &["not valid TOML", "line 1, column 8"],
    ),
    ("syntax_bare_word.toml", ALL, &["not valid TOML", "line 2"]),
    (
        "syntax_duplicate_key.toml",
        ALL,
        &["not valid TOML", "line 3", "duplicate key"],
    ),
    ("syntax_nul_byte.toml", ALL, &["not valid TOML", "line 2"]),
    (
        "unknown_section.toml",
        ALL,
        &["unknown section", "`drivers`"],
    ),
    (
        "section_not_a_table.toml",
        ALL,
        &["unknown section", "`transport`"],
    ),
    (
        "unknown_key_driver.toml",
        DRIVER,
        &["[driver]", "unknown field `ratee`"],
    ),
    ("unknown_key_filter_gyr.toml", FILTER, &["[filter]", "c3"]),
    (
        "unknown_key_transport.toml",
        TRANSPORT,
        &["[transport]", "unknown field `prefixx`"],
    ),
    (
        "wrong_type_rate.toml",
        DRIVER,
        &["[driver]", "\"fast\"", "rate"],
    ),
    ("wrong_type_seed.toml", DRIVER, &["[driver]", "-1", "seed"]),
    (
        "wrong_type_busy_poll.toml",
        CLIENT,
        &["[client]", "\"yes\"", "busy_poll"],
    ),
    (
        "wrong_type_outputs.toml",
        DRIVER,
        &["[driver]", "\"acc\"", "outputs"],
    ),
    ("unknown_output.toml", DRIVER, &["[driver]", "laser"]),
    (
        "duplicate_output.toml",
        DRIVER,
        &["driver.outputs", "entry 3", "twice"],
    ),
    ("empty_outputs.toml", DRIVER, &["driver.outputs", "[]"]),
    ("unknown_algorithm.toml", FILTER, &["[filter]", "ukf"]),
    ("unknown_source.toml", DRIVER, &["[driver]", "usb"]),
    ("rate_zero.toml", DRIVER, &["`driver.rate` = 0:"]),
    ("rate_negative.toml", DRIVER, &["`driver.rate` = -100:"]),
    ("rate_too_high.toml", DRIVER, &["`driver.rate` = 1000000:"]),
    ("rate_nan.toml", DRIVER, &["`driver.rate` = NaN:"]),
    ("rate_inf.toml", DRIVER, &["`driver.rate` = inf:"]),
    (
        "drift_neg_inf.toml",
        DRIVER,
        &["`driver.clock_drift_ppm` = -inf:"],
    ),
    (
        "noise_negative.toml",
        DRIVER,
        &["`driver.noise.gyr.noise_density` = -1:"],
    ),
    (
        "noise_nan.toml",
        DRIVER,
        &["`driver.noise.acc.bias_corr_time_s` = NaN:"],
    ),
    ("baud_unsupported.toml", DRIVER, &["`driver.baud` = 12345:"]),
    ("port_empty.toml", DRIVER, &["`driver.port` = \"\":"]),
    (
        "filter_noise_nan.toml",
        FILTER,
        &["`filter.gyr.noise_density` = NaN:"],
    ),
    (
        "filter_max_abs_inf.toml",
        FILTER,
        &["`filter.acc.max_abs` = inf:"],
    ),
    ("filter_c1_below_c0.toml", FILTER, &["`filter.gyr.c1` = 2:"]),
    ("filter_x0_word.toml", FILTER, &["[filter]", "\"last\""]),
    (
        "filter_spin_negative.toml",
        FILTER,
        &["[filter]", "-5", "spin_before_sleep_us"],
    ),
    (
        "client_buffer_zero.toml",
        CLIENT,
        &["`client.buffer_size` = 0:"],
    ),
    (
        "client_buffer_huge.toml",
        CLIENT,
        &["`client.buffer_size` = 100000:"],
    ),
    (
        "client_stale_zero.toml",
        CLIENT,
        &["`client.stale_after_ms` = 0:"],
    ),
    (
        "transport_prefix_slash.toml",
        TRANSPORT,
        &["transport.prefix `a/b`"],
    ),
    (
        "transport_prefix_empty.toml",
        TRANSPORT,
        &["transport.prefix ``"],
    ),
    (
        "transport_prefix_long.toml",
        TRANSPORT,
        &["transport.prefix `ppppp"],
    ),
    (
        "transport_root_relative.toml",
        TRANSPORT,
        &["transport.root_path `relative/iox2/`"],
    ),
    (
        "transport_root_long.toml",
        TRANSPORT,
        &["transport.root_path `/tmp/ddddd"],
    ),
    ("empty.toml", ALL, &["the file is empty"]),
    ("whitespace_only.toml", ALL, &["the file is empty"]),
    (
        "binary_garbage.toml",
        ALL,
        &["cannot read config file", "UTF-8"],
    ),
];

/// Corpus files used by the command-line cases rather than as configurations.
const OTHER_CORPUS: &[&str] = &["binary_garbage.bin", "README.md"];

/// The cases of one configuration file for each of its probes.
fn config_cases(inst: &Instance, file: &Path, probes: &[Probe], needles: &[&str]) -> Vec<Case> {
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut needles: Vec<&str> = needles.to_vec();
    needles.push(&name);
    let missing = inst.dir().join("no-such-input.mcap");
    let out = inst.dir().join("never-written.mcap");
    let cfg = file.to_path_buf();
    probes
        .iter()
        .map(|p| match p {
            Probe::Driver => case(
                &name,
                "mti-driver",
                &[&"--config", &cfg, &"show-config"],
                &needles,
            ),
            Probe::Filter => case(
                &name,
                "mti-filter",
                &[
                    &"--config",
                    &cfg,
                    &"offline",
                    &"--input",
                    &missing,
                    &"--output",
                    &out,
                ],
                &needles,
            ),
            Probe::Eval => case(
                &name,
                "mti",
                &[&"--config", &cfg, &"eval", &"--rate", &"0"],
                &needles,
            ),
        })
        .collect()
}

#[test]
fn every_bad_config_file_is_refused_with_a_one_line_cause() -> Result<()> {
    let inst = Instance::new("")?;
    let dir = corpus_dir();
    // every file of the corpus is in a table
    let mut listed: Vec<&str> = TOML_CORPUS.iter().map(|(f, _, _)| *f).collect();
    listed.extend(OTHER_CORPUS);
    let mut unlisted = Vec::new();
    for e in std::fs::read_dir(&dir)? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if !listed.contains(&name.as_str()) {
            unlisted.push(name);
        }
    }
    ensure!(
        unlisted.is_empty(),
        "corpus files in no table: {unlisted:?}"
    );
    for f in &listed {
        ensure!(
            dir.join(f).is_file(),
            "{f} is listed but not in {}",
            dir.display()
        );
    }

    let mut cases = Vec::new();
    for (file, probes, needles) in TOML_CORPUS {
        cases.extend(config_cases(&inst, &dir.join(file), probes, needles));
    }
    // too big to commit: a 1 MB array, 100 000 outputs, arrays nested 100 000 deep
    let huge = inst.dir().join("huge_array.toml");
    std::fs::write(
        &huge,
        format!("[driver]\nrate = [{}]\n", "1.0, ".repeat(200_000)),
    )?;
    cases.extend(config_cases(&inst, &huge, DRIVER, &["[driver]", "rate"]));
    let outputs = inst.dir().join("huge_outputs.toml");
    std::fs::write(
        &outputs,
        format!("[driver]\noutputs = [{}]\n", "\"acc\", ".repeat(100_000)),
    )?;
    cases.extend(config_cases(
        &inst,
        &outputs,
        DRIVER,
        &["driver.outputs", "entry 2"],
    ));
    let deep = inst.dir().join("deep_nesting.toml");
    std::fs::write(
        &deep,
        format!(
            "[driver]\nrate = {}{}\n",
            "[".repeat(100_000),
            "]".repeat(100_000)
        ),
    )?;
    cases.extend(config_cases(
        &inst,
        &deep,
        ALL,
        &["not valid TOML", "line 2"],
    ));
    run_all(&cases, inst.dir())?;
    ensure!(
        inst.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        inst.shm_files()
    );
    ensure!(
        inst.root_files().is_empty(),
        "left under the root: {:?}",
        inst.root_files()
    );
    Ok(())
}

/// A 2 s simulated recording and its damaged copies.
struct Recordings {
    good: PathBuf,
    bad: Vec<PathBuf>,
}

fn recordings(inst: &Instance) -> Result<Recordings> {
    let good = inst.dir().join("good.mcap");
    let out = Command::new(bin("mti-driver"))
        .arg("--config")
        .arg(&inst.config_path)
        .args(["--seed", "3", "simulate", "--duration", "2", "--output"])
        .arg(&good)
        .output()?;
    ensure!(
        out.status.success(),
        "simulate: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&good)?;
    ensure!(
        bytes.len() > 4096,
        "the recording is only {} bytes",
        bytes.len()
    );
    let mut bad = Vec::new();
    let mut write = |name: &str, data: &[u8]| -> Result<()> {
        let p = inst.dir().join(name);
        std::fs::write(&p, data)?;
        bad.push(p);
        Ok(())
    };
    write("cut_two_thirds.mcap", &bytes[..bytes.len() * 2 / 3])?;
    write("cut_after_magic.mcap", &bytes[..12])?;
    write("cut_last_byte.mcap", &bytes[..bytes.len() - 1])?;
    for (name, at) in [
        ("flipped_middle.mcap", bytes.len() / 2),
        ("flipped_quarter.mcap", bytes.len() / 4),
        ("flipped_summary.mcap", bytes.len() - 40),
    ] {
        let mut b = bytes.clone();
        b[at] ^= 0x10;
        write(name, &b)?;
    }
    write("empty.mcap", &[])?;
    // a valid recording without a single sample: `mti record` with no publisher
    let none = inst.dir().join("no_samples.mcap");
    let out = Command::new(bin("mti"))
        .arg("--config")
        .arg(&inst.config_path)
        .args(["record", "--duration", "0.05", "-o"])
        .arg(&none)
        .output()?;
    ensure!(
        out.status.success(),
        "mti record: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    bad.push(none);
    Ok(Recordings { good, bad })
}

#[test]
fn every_bad_recording_is_refused_by_each_reader() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = recordings(&inst)?;
    let cfg = inst.config_path.clone();
    let out = inst.dir().join("offline-out.mcap");
    let mut files = rec.bad.clone();
    files.push(inst.dir().join("missing.mcap"));
    files.push(inst.dir().to_path_buf()); // a directory
    files.push(corpus_dir().join("binary_garbage.bin"));
    files.push(corpus_dir().join("rate_nan.toml")); // a text file
    let mut cases = Vec::new();
    for f in &files {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let n: &[&str] = &[&name];
        cases.push(case(
            &format!("replay {name}"),
            "mti-driver",
            &[
                &"--config",
                &cfg,
                &"--source",
                &"replay",
                &"--replay",
                f,
                &"--speed",
                &"max",
            ],
            n,
        ));
        cases.push(case(
            &format!("offline {name}"),
            "mti-filter",
            &[
                &"--config",
                &cfg,
                &"offline",
                &"--input",
                f,
                &"--output",
                &out,
            ],
            n,
        ));
        cases.push(case(
            &format!("allan {name}"),
            "mti",
            &[&"--config", &cfg, &"allan", f],
            n,
        ));
    }
    run_all(&cases, inst.dir())?;
    ensure!(
        !out.exists(),
        "offline wrote {} from a bad input",
        out.display()
    );
    ensure!(
        inst.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        inst.shm_files()
    );
    ensure!(rec.good.is_file());
    Ok(())
}

#[test]
fn every_bad_command_line_is_refused_with_a_one_line_cause() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = recordings(&inst)?;
    let good = rec.good.clone();
    let cfg = inst.config_path.clone();
    let d = inst.dir().to_path_buf();
    let nowhere = d.join("no").join("such").join("dir");
    let rec_out = nowhere.join("x.mcap");
    let garbage = corpus_dir().join("binary_garbage.bin");
    let long_device = "x".repeat(65);
    let bad_up = Instance::new("[driver]\nrate = 0.0\n")?;
    let bad_up_cfg = bad_up.config_path.clone();
    let cfg_name = bad_up_cfg
        .file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned();
    let missing_cfg = d.join("missing.toml");
    let tty = "/dev/no-such-tty".to_owned();
    let link = nowhere.join("link");
    let c = &cfg;
    let cases = vec![
        // mti-driver
        case(
            "unknown flag",
            "mti-driver",
            &[&"--config", c, &"--bogus"],
            &["--bogus"],
        ),
        case(
            "rate 0",
            "mti-driver",
            &[&"--config", c, &"--rate", &"0", &"show-config"],
            &["command line", "`driver.rate` = 0:"],
        ),
        case(
            "rate nan",
            "mti-driver",
            &[&"--config", c, &"--rate", &"nan", &"show-config"],
            &["`driver.rate` = NaN:"],
        ),
        case(
            "rate negative",
            "mti-driver",
            &[&"--config", c, &"--rate=-5", &"show-config"],
            &["`driver.rate` = -5:"],
        ),
        case(
            "rate word",
            "mti-driver",
            &[&"--config", c, &"--rate", &"fast"],
            &["--rate", "fast"],
        ),
        case(
            "speed word",
            "mti-driver",
            &[&"--config", c, &"--speed", &"fast"],
            &["--speed", "fast"],
        ),
        case(
            "speed 0",
            "mti-driver",
            &[&"--config", c, &"--speed", &"0"],
            &["--speed", "`0`"],
        ),
        case(
            "speed negative",
            "mti-driver",
            &[&"--config", c, &"--speed=-2"],
            &["--speed", "-2"],
        ),
        case(
            "replay without file",
            "mti-driver",
            &[&"--config", c, &"--source", &"replay"],
            &["--replay"],
        ),
        case(
            "unknown source",
            "mti-driver",
            &[&"--config", c, &"--source", &"usb"],
            &["--source", "usb"],
        ),
        case(
            "empty device",
            "mti-driver",
            &[&"--config", c, &"--device", &"", &"show-config"],
            &["invalid device name ``"],
        ),
        case(
            "device with slash",
            "mti-driver",
            &[&"--config", c, &"--device", &"a/b", &"show-config"],
            &["invalid device name `a/b`"],
        ),
        case(
            "device with space",
            "mti-driver",
            &[&"--config", c, &"--device", &"imu 0", &"show-config"],
            &["`imu 0`"],
        ),
        case(
            "device too long",
            "mti-driver",
            &[&"--config", c, &"--device", &long_device, &"show-config"],
            &[&long_device],
        ),
        case(
            "baud",
            "mti-driver",
            &[&"--config", c, &"--baud", &"12345", &"show-config"],
            &["`driver.baud` = 12345:"],
        ),
        case(
            "empty port",
            "mti-driver",
            &[&"--config", c, &"--port", &"", &"show-config"],
            &["`driver.port`"],
        ),
        case(
            "missing port",
            "mti-driver",
            &[
                &"--config",
                c,
                &"--source",
                &"serial",
                &"--port",
                &tty,
                &"--count",
                &"1",
            ],
            &[&tty],
        ),
        case(
            "port is a file",
            "mti-driver",
            &[
                &"--config",
                c,
                &"--source",
                &"serial",
                &"--port",
                &garbage,
                &"--count",
                &"1",
            ],
            &["binary_garbage.bin"],
        ),
        case(
            "port is a directory",
            "mti-driver",
            &[
                &"--config",
                c,
                &"--source",
                &"serial",
                &"--port",
                &d,
                &"--count",
                &"1",
            ],
            &[&d.display().to_string()],
        ),
        case(
            "missing config",
            "mti-driver",
            &[&"--config", &missing_cfg, &"show-config"],
            &["cannot read config file", "missing.toml"],
        ),
        case(
            "config is a directory",
            "mti-driver",
            &[&"--config", &d, &"show-config"],
            &["cannot read config file", &d.display().to_string()],
        ),
        case(
            "record into a missing folder",
            "mti-driver",
            &[&"--config", c, &"--count", &"5", &"--record", &rec_out],
            &["x.mcap"],
        ),
        case(
            "decode missing",
            "mti-driver",
            &[&"--config", c, &"decode", &d.join("missing.bin")],
            &["missing.bin"],
        ),
        case(
            "decode a directory",
            "mti-driver",
            &[&"--config", c, &"decode", &d],
            &[&d.display().to_string()],
        ),
        case(
            "simulate into a directory",
            "mti-driver",
            &[
                &"--config",
                c,
                &"simulate",
                &"--duration",
                &"1",
                &"--output",
                &d,
            ],
            &[&d.display().to_string()],
        ),
        case(
            "simulate duration 0",
            "mti-driver",
            &[
                &"--config",
                c,
                &"simulate",
                &"--duration",
                &"0",
                &"--output",
                &d.join("s.mcap"),
            ],
            &["`--duration` = 0:"],
        ),
        case(
            "simulate duration nan",
            "mti-driver",
            &[
                &"--config",
                c,
                &"simulate",
                &"--duration",
                &"nan",
                &"--output",
                &d.join("s.mcap"),
            ],
            &["`--duration` = NaN:"],
        ),
        case(
            "emulate into a missing folder",
            "mti-emulator",
            &[&"--config", c, &"--pty", &link],
            &["link"],
        ),
        case(
            "emulate corrupt rate",
            "mti-emulator",
            &[
                &"--config",
                c,
                &"--pty",
                &d.join("l1"),
                &"--corrupt-rate",
                &"2",
            ],
            &["--corrupt-rate 2"],
        ),
        case(
            "emulate drift nan",
            "mti-emulator",
            &[
                &"--config",
                c,
                &"--pty",
                &d.join("l2"),
                &"--drift-ppm",
                &"nan",
            ],
            &["`--drift-ppm` = NaN:"],
        ),
        case(
            "emulate burst inf",
            "mti-emulator",
            &[
                &"--config",
                c,
                &"--pty",
                &d.join("l3"),
                &"--burst-ms",
                &"inf",
            ],
            &["`--burst-ms` = inf:"],
        ),
        case(
            "emulate unplug negative",
            "mti-emulator",
            &[
                &"--config",
                c,
                &"--pty",
                &d.join("l4"),
                &"--unplug-after=-1",
            ],
            &["`--unplug-after` = -1:"],
        ),
        case(
            "emulate rate 0",
            "mti-emulator",
            &[&"--config", c, &"--pty", &d.join("l5"), &"--rate", &"0"],
            &["`--rate` = 0:"],
        ),
        case(
            "emulate baud",
            "mti-emulator",
            &[&"--config", c, &"--pty", &d.join("l6"), &"--baud", &"12345"],
            &["--baud 12345"],
        ),
        // mti-filter
        case(
            "filter unknown flag",
            "mti-filter",
            &[&"--config", c, &"--bogus"],
            &["--bogus"],
        ),
        case(
            "filter algorithm",
            "mti-filter",
            &[&"--config", c, &"--algorithm", &"ukf"],
            &["--algorithm", "ukf"],
        ),
        case(
            "filter empty device",
            "mti-filter",
            &[&"--config", c, &"--device", &""],
            &["invalid device name ``"],
        ),
        case(
            "offline without output",
            "mti-filter",
            &[&"--config", c, &"offline", &"--input", &good],
            &["--output"],
        ),
        case(
            "offline into a missing folder",
            "mti-filter",
            &[
                &"--config",
                c,
                &"offline",
                &"--input",
                &good,
                &"--output",
                &rec_out,
            ],
            &["x.mcap"],
        ),
        case(
            "offline into a directory",
            "mti-filter",
            &[
                &"--config",
                c,
                &"offline",
                &"--input",
                &good,
                &"--output",
                &d,
            ],
            &[&d.display().to_string()],
        ),
        // mti
        case(
            "mti unknown command",
            "mti",
            &[&"--config", c, &"bogus"],
            &["bogus"],
        ),
        case(
            "echo unknown topic",
            "mti",
            &[&"--config", c, &"echo", &"imu"],
            &["imu"],
        ),
        case(
            "echo bad client config",
            "mti",
            &[
                &"--config",
                &corpus_dir().join("client_buffer_zero.toml"),
                &"echo",
                &"raw",
            ],
            &["client_buffer_zero.toml", "`client.buffer_size` = 0:"],
        ),
        case(
            "hz duration inf",
            "mti",
            &[&"--config", c, &"hz", &"raw", &"--duration", &"inf"],
            &["`--duration` = inf:"],
        ),
        case(
            "hz duration huge",
            "mti",
            &[&"--config", c, &"hz", &"raw", &"--duration", &"1e30"],
            &["`--duration` = 1000000000000000000000000000000:"],
        ),
        case(
            "hz duration negative",
            "mti",
            &[&"--config", c, &"hz", &"raw", &"--duration=-1"],
            &["`--duration` = -1:"],
        ),
        case(
            "record duration nan",
            "mti",
            &[
                &"--config",
                c,
                &"record",
                &"-o",
                &d.join("r.mcap"),
                &"--duration",
                &"nan",
            ],
            &["`--duration` = NaN:"],
        ),
        case(
            "record duration inf",
            "mti",
            &[
                &"--config",
                c,
                &"record",
                &"-o",
                &d.join("r.mcap"),
                &"--duration",
                &"inf",
            ],
            &["`--duration` = inf:"],
        ),
        case(
            "record into a missing folder",
            "mti",
            &[
                &"--config",
                c,
                &"record",
                &"-o",
                &rec_out,
                &"--duration",
                &"1",
            ],
            &["x.mcap"],
        ),
        case(
            "record unknown topic",
            "mti",
            &[
                &"--config",
                c,
                &"record",
                &"-o",
                &d.join("r.mcap"),
                &"--topics",
                &"raw,imu",
            ],
            &["imu"],
        ),
        case(
            "eval scenario",
            "mti",
            &[&"--config", c, &"eval", &"--scenario", &"bogus"],
            &["bogus"],
        ),
        case(
            "eval rate 0",
            "mti",
            &[&"--config", c, &"eval", &"--rate", &"0"],
            &["`--rate` = 0:"],
        ),
        case(
            "eval duration inf",
            "mti",
            &[&"--config", c, &"eval", &"--duration=inf"],
            &["`--duration` = inf:"],
        ),
        case(
            "eval duration negative",
            "mti",
            &[&"--config", c, &"eval", &"--duration=-1"],
            &["`--duration` = -1:"],
        ),
        case(
            "eval noise scale",
            "mti",
            &[&"--config", c, &"eval", &"--noise-scale=-1"],
            &["`--noise-scale` = -1:"],
        ),
        case(
            "up rate 0",
            "mti",
            &[&"--config", c, &"up", &"--rate", &"0"],
            &["`driver.rate` = 0:"],
        ),
        case(
            "up bad config",
            "mti",
            &[&"--config", &bad_up_cfg, &"up"],
            &[&cfg_name, "`driver.rate` = 0:"],
        ),
        case(
            "up status inf",
            "mti",
            &[&"--config", c, &"up", &"--status-every", &"inf"],
            &["`--status-every` = inf:"],
        ),
        case(
            "up device",
            "mti",
            &[&"--config", c, &"--device", &"a/b", &"up"],
            &["`a/b`"],
        ),
        case(
            "allan topic",
            "mti",
            &[&"--config", c, &"allan", &good, &"--topic", &"imu"],
            &["imu"],
        ),
        case(
            "allan plot format",
            "mti",
            &[&"--config", c, &"allan", &good, &"--plot", &d.join("x.bmp")],
            &["x.bmp"],
        ),
        case(
            "allan without file",
            "mti",
            &[&"--config", c, &"allan"],
            &["<FILE"],
        ),
    ];
    run_all(&cases, inst.dir())?;
    ensure!(
        !rec_out.exists() && !nowhere.exists(),
        "something created {}",
        nowhere.display()
    );
    ensure!(
        inst.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        inst.shm_files()
    );
    ensure!(
        bad_up.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        bad_up.shm_files()
    );
    Ok(())
}

/// Garbage on the Xbus decoder is not an error: it is skipped and counted (DESIGN.md, Faults).
#[test]
fn decoding_garbage_skips_and_counts_every_byte() -> Result<()> {
    let inst = Instance::new("")?;
    let garbage = corpus_dir().join("binary_garbage.bin");
    let len = std::fs::metadata(&garbage)?.len();
    let o = run(
        "mti-driver",
        &["decode".into(), garbage.clone().into()],
        inst.dir(),
    )?;
    ensure!(
        !o.timed_out && o.code == Some(0),
        "exit {:?}: {}",
        o.code,
        o.stderr
    );
    ensure!(!o.stderr.contains("panicked"), "{}", o.stderr);
    // the summary: `<n> frames (…), …, <k> bytes skipped`
    let summary = o
        .stderr
        .lines()
        .find(|l| l.contains("bytes skipped"))
        .with_context(|| format!("no summary in {:?}", o.stderr))?;
    let number_before = |word: &str| -> Result<u64> {
        let i = summary
            .find(word)
            .with_context(|| format!("no {word} in {summary}"))?;
        summary[..i]
            .split_whitespace()
            .last()
            .and_then(|n| n.parse().ok())
            .with_context(|| format!("no number before {word} in {summary}"))
    };
    let frames = number_before(" frames")?;
    let skipped = number_before(" bytes skipped")?;
    let json_lines = o.stdout.lines().filter(|l| !l.trim().is_empty()).count() as u64;
    ensure!(
        json_lines == frames,
        "{json_lines} lines on stdout for {frames} frames"
    );
    if frames == 0 {
        ensure!(
            skipped == len,
            "{skipped} of {len} bytes counted as skipped"
        );
    } else {
        ensure!(
            skipped > 0 && skipped < len,
            "{skipped} of {len} skipped with {frames} frames"
        );
    }
    Ok(())
}

#[test]
fn the_one_line_rule_rejects_what_it_should() {
    let log = "2026-12-13T15:27:58.952099Z ERROR mti_logging: x"; // text-ok: input of the message-rule unit test
    assert!(cause_line("mti", &format!("{log}\nmti: error: bad `k`\n")).is_ok());
    // a cause over two lines, a second cause, none, a usage text, clap's unfolded form
    assert!(cause_line("mti", "mti: error: bad\n  |\n1 | [driver\n").is_err());
    assert!(cause_line("mti", "mti: error: a\nmti: error: b\n").is_err());
    assert!(cause_line("mti", &format!("{log}\n")).is_err());
    assert!(cause_line("mti", "mti: error: a\nUsage: mti\n").is_err());
    assert!(cause_line("mti", "error: unexpected argument\n").is_err());
    assert!(cause_line("mti", "thread 'main' panicked at x.rs:1:1\n").is_err());
}
