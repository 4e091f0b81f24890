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
    // static: algorithm → the six axes' (adev at τ = 1 s, B)
    let mut allan: HashMap<String, Vec<(f64, f64)>> = HashMap::new();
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
        if key.0 == "static" {
            let axes = v["allan"].as_array().expect("static line has allan terms");
            assert_eq!(axes.len(), 6, "{line}");
            let terms = axes
                .iter()
                .map(|a| {
                    for k in ["sensor", "axis", "N", "B", "B_tau_s", "K", "adev_1s"] {
                        assert!(a.get(k).is_some(), "allan axis lacks {k}: {a}");
                    }
                    (
                        a["adev_1s"].as_f64().expect("adev_1s"),
                        a["B"].as_f64().expect("B"),
                    )
                })
                .collect();
            allan.insert(key.1.clone(), terms);
        } else {
            assert!(v.get("allan").is_none(), "{line}");
        }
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

    // static, issue 6 acceptance 3: msharkf's Allan deviation at τ = 1 s at most 1/10 of raw
    // and its B no worse than raw, on every axis
    assert_eq!(
        allan.len(),
        6,
        "every algorithm of the static scenario has allan terms"
    );
    for (i, (m, raw)) in allan["msharkf"].iter().zip(&allan["raw"]).enumerate() {
        assert!(
            m.0 <= raw.0 / 10.0,
            "axis {i}: adev(1 s) msharkf {} raw {}",
            m.0,
            raw.0
        );
        assert!(m.1 <= raw.1, "axis {i}: B msharkf {} raw {}", m.1, raw.1);
    }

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
