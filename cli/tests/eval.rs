//! `mti eval --json` with the default parameters: the claims EVALUATION.md makes, checked on
//! the real command (all three scenarios at their default lengths, seed 1).

use serde_json::Value;
use std::collections::HashMap;

fn mean(v: &Value) -> f64 {
    let a = v.as_array().expect("array of 3");
    assert_eq!(a.len(), 3);
    a.iter().map(|x| x.as_f64().expect("number")).sum::<f64>() / 3.0
}

#[test]
fn default_parameters_meet_the_evaluation_claims() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mti"))
        .args(["eval", "--json", "--scenario", "all"])
        .output()
        .expect("run mti eval");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // (scenario, algorithm) → (gyr mean RMSE rad/s, acc mean RMSE m/s²)
    let mut r: HashMap<(String, String), (f64, f64)> = HashMap::new();
    for line in String::from_utf8(out.stdout).expect("utf-8").lines() {
        let v: Value = serde_json::from_str(line).expect("json line");
        assert!(
            v["lag_ms"]["gyr"].is_number() && v["lag_ms"]["acc"].is_number(),
            "{line}"
        );
        let key = (
            v["scenario"].as_str().unwrap_or("").to_owned(),
            v["algorithm"].as_str().unwrap_or("").to_owned(),
        );
        r.insert(key, (mean(&v["rmse"]["gyr"]), mean(&v["rmse"]["acc"])));
    }
    assert_eq!(r.len(), 18, "3 scenarios × 6 algorithms");
    let get = |s: &str, a: &str| r[&(s.to_owned(), a.to_owned())];

    // static: at most 1/10 of raw for both sensors
    let (m, raw) = (get("static", "msharkf"), get("static", "raw"));
    assert!(
        m.0 <= raw.0 / 10.0 && m.1 <= raw.1 / 10.0,
        "static msharkf {m:?} raw {raw:?}"
    );

    // mixed: below the hindsight oracle for both sensors
    let (m, o) = (get("mixed", "msharkf"), get("mixed", "oracle"));
    assert!(m.0 < o.0 && m.1 < o.1, "mixed msharkf {m:?} oracle {o:?}");

    // dynamic: within 1.5× of the oracle and the lowest of the family, for both sensors
    let (m, o) = (get("dynamic", "msharkf"), get("dynamic", "oracle"));
    assert!(
        m.0 <= 1.5 * o.0 && m.1 <= 1.5 * o.1,
        "dynamic msharkf {m:?} oracle {o:?}"
    );
    for a in ["raw", "kf", "shakf", "arkf"] {
        let other = get("dynamic", a);
        assert!(
            m.0 < other.0 && m.1 < other.1,
            "dynamic (gyr, acc): msharkf {m:?} vs {a} {other:?}"
        );
    }
}
