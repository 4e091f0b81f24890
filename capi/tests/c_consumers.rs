//! C and C++ programs built with the system compilers against the checked-in header and the
//! static library consume a live driver and filter (real processes, an isolated iceoryx2
//! instance), next to a Rust client: the C program's 1000 filtered samples are contiguous and
//! equal, field by field, to the Rust client's; the C++ attitude example runs.

use anyhow::{Context, Result, bail, ensure};
use mti_client::SubscriptionThread;
use mti_schemas::FilteredImuSample;
use mti_schemas::config::ClientConfig;
use mti_tests::Instance;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const COUNT: usize = 1000;

/// The static library this test's build made: `cargo test` writes it into
/// `target/<profile>/deps/` (a `cargo build` also copies it up into `target/<profile>/`,
/// which a later `cargo test` leaves stale), so the newer of the two.
fn static_lib() -> Result<PathBuf> {
    let dir = mti_tests::bin("");
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    [dir.join("deps/libmti.a"), dir.join("libmti.a")]
        .into_iter()
        .filter_map(|p| modified(&p).map(|t| (t, p)))
        .max()
        .map(|(_, p)| p)
        .with_context(|| format!("no libmti.a in {} or its deps/", dir.display()))
}

fn capi_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Compiles `source` with `compiler` (`$CC`/`$CXX` when set) and the given standard
/// against `include/` and `libmti.a`.
fn compile(compiler_env: &str, default: &str, std: &str, source: &str, out: &Path) -> Result<()> {
    let compiler = std::env::var(compiler_env).unwrap_or_else(|_| default.to_owned());
    let lib = static_lib()?;
    let output = Command::new(&compiler)
        .arg(format!("-std={std}"))
        .args(["-Wall", "-Wextra", "-Werror", "-I"])
        .arg(capi_dir().join("include"))
        .arg(capi_dir().join(source))
        .arg(&lib)
        .args(["-lpthread", "-ldl", "-lm", "-lrt", "-o"])
        .arg(out)
        .output()
        .with_context(|| format!("running {compiler}"))?;
    ensure!(
        output.status.success(),
        "{compiler} {source} failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    Ok(())
}

fn start(exe: &Path, args: &[&str], stdout: &Path) -> Result<Child> {
    Ok(Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(stdout)?)
        .stderr(std::fs::File::create(stdout.with_extension("err"))?)
        .spawn()?)
}

/// The tokens the C program prints for a sample's own fields, from the Rust sample.
fn expected_tokens(s: &FilteredImuSample) -> Vec<String> {
    let mut t: Vec<String> = [
        s.seq,
        s.session,
        s.stamp_ns,
        s.recv_ns,
        s.raw_publish_ns,
        s.publish_ns,
        u64::from(s.algorithm),
        u64::from(s.flags),
        u64::from(s.present),
        u64::from(s.status_word),
    ]
    .iter()
    .map(u64::to_string)
    .collect();
    let floats = s
        .acc
        .iter()
        .chain(&s.gyr)
        .chain(&s.mag)
        .chain(std::iter::once(&s.temperature))
        .chain(&s.alpha)
        .chain(&s.r_hat)
        .chain(&s.noise_std)
        .chain(&s.smoothing_tau_s);
    t.extend(floats.map(|v| format!("{:016x}", v.to_bits())));
    t
}

struct CSample {
    seq: u64,
    fields: Vec<String>,
    missed_before: u64,
    new_session: bool,
}

/// The other lines of a program's output, by their first word.
type Lines = BTreeMap<String, Vec<String>>;

fn parse_c_output(text: &str) -> Result<(Vec<CSample>, Lines)> {
    let mut samples = Vec::new();
    let mut other = BTreeMap::new();
    for line in text.lines() {
        let tok: Vec<&str> = line.split_whitespace().collect();
        match tok.first() {
            Some(&"sample") => {
                ensure!(tok.len() == 13 + 34, "short sample line: {line}");
                let mut fields: Vec<String> = tok[1..11].iter().map(|s| s.to_string()).collect();
                fields.extend(tok[13..].iter().map(|s| s.to_string()));
                samples.push(CSample {
                    seq: tok[1].parse()?,
                    fields,
                    missed_before: tok[11].parse()?,
                    new_session: tok[12] == "1",
                });
            }
            Some(key) => {
                other.insert(
                    key.to_string(),
                    tok[1..].iter().map(|s| s.to_string()).collect(),
                );
            }
            None => {}
        }
    }
    Ok((samples, other))
}

#[test]
fn c_and_cpp_programs_receive_what_a_rust_client_receives() -> Result<()> {
    let inst = Instance::new("")?;
    let c_exe = inst.dir().join("filtered_consumer");
    let cpp_exe = inst.dir().join("attitude");
    compile("CC", "cc", "c11", "examples/c/filtered_consumer.c", &c_exe)?;
    compile("CXX", "g++", "c++17", "examples/cpp/attitude.cpp", &cpp_exe)?;

    // the Rust reference client, subscribed before anything publishes
    let config = ClientConfig {
        buffer_size: 4096,
        ..ClientConfig::default()
    };
    let mut rust =
        SubscriptionThread::<FilteredImuSample>::spawn("imu0", &inst.transport, &config, 1 << 16)?;
    let _driver = inst.spawn("mti-driver", &["--rate", "500", "--seed", "7"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    let mut seen: BTreeMap<u64, FilteredImuSample> = BTreeMap::new();
    let first = rust
        .recv_timeout(Duration::from_secs(20))?
        .context("no filtered sample within 20 s")?;
    seen.insert(first.sample.seq, first.sample);

    let (prefix, root) = (
        inst.transport.prefix.as_str(),
        inst.transport.root_path.as_str(),
    );
    let count = COUNT.to_string();
    let outputs = [
        inst.dir().join("c-recv.txt"),
        inst.dir().join("c-epoll.txt"),
        inst.dir().join("cpp.txt"),
    ];
    let mut children = vec![
        start(&c_exe, &["recv", prefix, root, &count], &outputs[0])?,
        start(&c_exe, &["epoll", prefix, root, &count], &outputs[1])?,
        start(&cpp_exe, &[prefix, root, "500"], &outputs[2])?,
    ];
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut statuses = vec![None; children.len()];
    while statuses.iter().any(Option::is_none) {
        if Instant::now() > deadline {
            for c in &mut children {
                let _ = c.kill();
                let _ = c.wait();
            }
            bail!("the C/C++ consumers did not finish within 60 s");
        }
        if let Some(d) = rust.recv_timeout(Duration::from_millis(10))? {
            seen.insert(d.sample.seq, d.sample);
        }
        for (c, st) in children.iter_mut().zip(statuses.iter_mut()) {
            if st.is_none() {
                *st = c.try_wait()?;
            }
        }
    }
    for (st, out) in statuses.iter().zip(&outputs) {
        let st = st.context("exit status")?;
        ensure!(
            st.success(),
            "{} exited with {st}: {}",
            out.display(),
            std::fs::read_to_string(out.with_extension("err")).unwrap_or_default()
        );
    }

    for out in &outputs[..2] {
        let (samples, other) = parse_c_output(&std::fs::read_to_string(out)?)?;
        assert_eq!(samples.len(), COUNT, "{}", out.display());
        // the Rust client has everything up to the C program's last sample
        let last = samples[COUNT - 1].seq;
        let until = Instant::now() + Duration::from_secs(10);
        while seen.keys().next_back().is_none_or(|&s| s < last) && Instant::now() < until {
            if let Some(d) = rust.recv_timeout(Duration::from_millis(50))? {
                seen.insert(d.sample.seq, d.sample);
            }
        }
        for (i, s) in samples.iter().enumerate() {
            if i > 0 {
                assert_eq!(
                    s.seq,
                    samples[i - 1].seq + 1,
                    "{}: seq jumps",
                    out.display()
                );
                assert!(!s.new_session);
            }
            assert_eq!(s.missed_before, 0);
            let r = seen
                .get(&s.seq)
                .with_context(|| format!("the Rust client has no seq {}", s.seq))?;
            assert_eq!(
                s.fields,
                expected_tokens(r),
                "{}: seq {} differs from the Rust client's",
                out.display(),
                s.seq
            );
        }
        let stats = &other["stats"];
        assert!(stats[0].parse::<usize>()? >= COUNT, "stats {stats:?}");
        assert_eq!(stats[1], "0", "missed: {stats:?}");
        assert_eq!(stats[2], "1", "sessions: {stats:?}");
        assert!(matches!(
            other["nonblocking"][0].as_str(),
            "MTI_OK" | "MTI_EMPTY"
        ));
        assert_eq!(other["bad_device"], ["MTI_ERR_DEVICE_NAME", "1"]);
    }
    assert_eq!(rust.stats().missed, 0);

    // C++: at rest the estimator's roll and pitch stay near level
    let text = std::fs::read_to_string(&outputs[2])?;
    let (_, other) = parse_c_output(&text)?;
    let fin = &other["final"];
    let (roll, pitch): (f64, f64) = (fin[1].parse()?, fin[3].parse()?);
    assert!(roll.abs() < 3.0 && pitch.abs() < 3.0, "{text}");
    assert_eq!(fin[5], "500", "received: {text}");
    assert_eq!(fin[7], "0", "missed: {text}");
    assert_eq!(
        text.lines().filter(|l| l.starts_with("seq ")).count(),
        5,
        "{text}"
    );
    assert_eq!(other["error"], ["MTI_ERR_DEVICE_NAME"]);
    Ok(())
}
