//! CLI tests of `edc classify`, `triplet estimate` and `bench triplet`.

use crate::common::{json, run};
use std::io::Write;

fn write_tmp(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::NamedTempFile::new().expect("temp file");
    f.write_all(text.as_bytes()).expect("write");
    f
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn assert_bad(out: &std::process::Output, needle: &str) {
    assert_eq!(out.status.code(), Some(2), "stderr: {}", stderr(out));
    assert!(out.stdout.is_empty(), "partial output: {:?}", out.stdout);
    let e = stderr(out);
    assert_eq!(e.trim().lines().count(), 1, "one line expected: {e}");
    assert!(e.contains(needle), "`{needle}` not in: {e}");
    assert!(!e.contains("panicked"), "{e}");
}

fn dist_ok(v: &serde_json::Value) {
    let p = v.as_array().expect("array");
    assert_eq!(p.len(), 20);
    let s: f64 = p.iter().map(|x| x.as_f64().unwrap()).sum();
    assert!((s - 1.0).abs() < 1e-9, "sum {s}");
    assert!(p.iter().all(|x| x.as_f64().unwrap() >= 0.0));
}

#[test]
fn edc_classify_lines_in_order() {
    let input = concat!(
        "{\"a\": [0, 0], \"b\": [0, 1], \"c\": [-1, 2.5]}\n",
        "{\"a\": [0, 0], \"b\": [0, 1], \"c\": [1, -1]}\n",
        "\n",
        "{\"a\": [5, 5], \"b\": [7, 5], \"c\": [6, 4.7]}\n",
    );
    let out = run(&["edc", "classify"], input);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let states: Vec<u64> = text
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["state"]
                .as_u64()
                .unwrap()
        })
        .collect();
    // (6, 4.7) w.r.t. A=(5,5) → B=(7,5): right of A→B, frame (0.15, 0.5) → state 8
    assert_eq!(states, vec![1, 20, 8]);
}

#[test]
fn edc_classify_bad_input_names_the_line() {
    let ok = "{\"a\": [0, 0], \"b\": [0, 1], \"c\": [1, 1]}\n";
    assert_bad(
        &run(
            &["edc", "classify"],
            &format!("{ok}{{\"a\": [0, 0], \"b\": [0, 0], \"c\": [1, 1]}}\n"),
        ),
        "line 2",
    );
    assert_bad(
        &run(&["edc", "classify"], "{\"a\": [0, 0], \"b\": [0, 1]}\n"),
        "line 1",
    );
    assert_bad(
        &run(
            &["edc", "classify"],
            "{\"a\": [0], \"b\": [0, 1], \"c\": [1, 1]}\n",
        ),
        "line 1",
    );
    assert_bad(&run(&["edc", "classify"], "not json\n"), "line 1");
    assert_bad(
        &run(
            &["edc", "classify"],
            "{\"a\": [1e999, 0], \"b\": [0, 1], \"c\": [1, 1]}\n",
        ),
        "line 1",
    );
}

const VIEWS: &str = r#"{"views": [
  {"a": 0.3, "b": 0.9, "c": -0.2, "heading": 1.2},
  {"a": -0.5, "b": 0.4, "c": -1.0, "heading": 0.5},
  {"a": 1.0, "b": 1.8, "c": 0.7}],
  "azimuth_noise_deg": 2, "heading_noise_deg": 5}"#;

#[test]
fn triplet_estimate_all_methods() {
    let f = write_tmp(VIEWS);
    let path = f.path().to_str().unwrap();
    for m in ["full", "fast", "baseline"] {
        let out = run(
            &[
                "triplet", "estimate", "--input", path, "--method", m, "--seed", "3",
            ],
            "",
        );
        assert!(out.status.success(), "{m}: {}", stderr(&out));
        let v = json(&out);
        dist_ok(&v["distribution"]);
        let k = v["map_state"].as_u64().unwrap();
        assert!((1..=20).contains(&k));
        assert!(v["elapsed_ms"].as_f64().unwrap() >= 0.0);
        assert_eq!(v["camera_states"].as_array().unwrap().len(), 3);
        assert!(v["views_used"].as_array().is_some_and(|u| u.len() <= 3));
        assert!(v["widened"].is_boolean());
        assert!(v["fallback"].is_null() || v["fallback"].is_string());
        // same seed, same JSON apart from elapsed_ms
        let mut again = json(&run(
            &[
                "triplet", "estimate", "--input", path, "--method", m, "--seed", "3",
            ],
            "",
        ));
        let mut first = v.clone();
        first["elapsed_ms"] = 0.into();
        again["elapsed_ms"] = 0.into();
        assert_eq!(first, again, "{m} not deterministic");
    }
}

/// Views no camera path explains (A and B 0.5° apart, headings pointing away from every
/// locus) are valid input: a distribution that says it fell back, not an error.
#[test]
fn triplet_estimate_answers_inconsistent_views() {
    let f = write_tmp(
        r#"{"views": [
  {"a": 0.2, "b": 1.0, "c": 3.0, "heading": 3.1},
  {"a": -2.9, "b": 2.9, "c": -3.0, "heading": -3.1},
  {"a": 0.5, "b": 0.5087, "c": 0.0, "heading": 1.5},
  {"a": 2.0, "b": 2.2, "c": -2.2}]}"#,
    );
    for m in ["full", "fast", "baseline"] {
        let out = run(
            &[
                "triplet",
                "estimate",
                "--input",
                f.path().to_str().unwrap(),
                "--method",
                m,
            ],
            "",
        );
        assert!(out.status.success(), "{m}: {}", stderr(&out));
        let v = json(&out);
        dist_ok(&v["distribution"]);
        assert_eq!(v["camera_states"].as_array().unwrap().len(), 4);
    }
}

#[test]
fn triplet_estimate_bad_input() {
    assert_bad(
        &run(
            &["triplet", "estimate", "--input", "/nonexistent/views.json"],
            "",
        ),
        "/nonexistent/views.json",
    );
    let cases = [
        (r#"{"views": [{"a": 1, "b": 2}]}"#, "missing field `c`"),
        (
            r#"{"views": [{"a": 1, "b": 2, "c": 3}, {"a": 1, "b": 2, "c": 3}]}"#,
            "views[0].heading",
        ),
        (
            r#"{"views": [{"a": 1, "b": 2, "c": 3}], "azimuth_noise_deg": -1}"#,
            "azimuth_noise_deg",
        ),
        (r#"{"views": [{"a": 1, "b": 2, "c": "x"}]}"#, "line 1"),
        (r#"{"views": []"#, "line 1"),
        (r#"{"views": [{"a": 1e400, "b": 2, "c": 3}]}"#, "line 1"),
        (
            r#"{"views": [], "params": {"full": {"draws": 0}}}"#,
            "full.draws",
        ),
    ];
    for (text, needle) in cases {
        let f = write_tmp(text);
        assert_bad(
            &run(
                &["triplet", "estimate", "--input", f.path().to_str().unwrap()],
                "",
            ),
            needle,
        );
    }
    let f = write_tmp(VIEWS);
    let out = run(
        &[
            "triplet",
            "estimate",
            "--input",
            f.path().to_str().unwrap(),
            "--method",
            "best",
        ],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn bench_triplet_small_run() {
    let out = run(&["bench", "triplet", "--trials", "6", "--seed", "1"], "");
    assert!(out.status.success(), "{}", stderr(&out));
    let v = json(&out);
    for m in ["full", "fast", "baseline"] {
        let s = &v[m];
        for k in ["dmse", "gmd", "entropy", "gt_rating"] {
            let q = s[k].as_array().unwrap_or_else(|| panic!("{m}.{k}"));
            assert_eq!(q.len(), 3);
            let q: Vec<f64> = q.iter().map(|x| x.as_f64().unwrap()).collect();
            assert!(q[0] <= q[1] && q[1] <= q[2], "{m}.{k} {q:?}");
        }
        assert!(s["ms_per_triplet"].as_f64().unwrap() >= 0.0);
    }
    let mut again = json(&run(
        &["bench", "triplet", "--trials", "6", "--seed", "1"],
        "",
    ));
    let mut first = v.clone();
    for m in ["full", "fast", "baseline"] {
        first[m]["ms_per_triplet"] = 0.into();
        again[m]["ms_per_triplet"] = 0.into();
    }
    assert_eq!(first, again);
}

/// The gold row: the exact posterior scored like a method, and every method compared
/// with it on the same trials; the proper scores on every method.
#[test]
fn bench_triplet_gold_row_and_proper_scores() {
    let out = run(
        &[
            "bench",
            "triplet",
            "--trials",
            "4",
            "--gold-trials",
            "2",
            "--gold-draws",
            "20",
            "--gold-grid",
            "200",
            "--methods",
            "fast",
            "--seed",
            "2",
        ],
        "",
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let v = json(&out);
    for k in ["accuracy", "brier", "log_score", "ece"] {
        assert!(v["fast"][k].as_f64().is_some(), "fast.{k}");
        assert!(v["gold"][k].as_f64().is_some(), "gold.{k}");
    }
    assert_eq!(v["gold"]["trials"], 2);
    assert_eq!(v["gold"]["draws"], 20);
    assert!(v["gold"]["methods"]["fast"]["tv_median"].as_f64().is_some());
    assert_eq!(v["fast"]["failures"], 0);
    assert_bad(
        &run(
            &["bench", "triplet", "--trials", "2", "--gold-trials", "3"],
            "",
        ),
        "--gold-trials",
    );
    assert_bad(
        &run(
            &[
                "bench",
                "triplet",
                "--trials",
                "2",
                "--gold-trials",
                "1",
                "--gold-draws",
                "0",
            ],
            "",
        ),
        "--gold-draws",
    );
}

#[test]
fn bench_triplet_bad_args() {
    assert_bad(
        &run(&["bench", "triplet", "--noise-deg", "-1"], ""),
        "--noise-deg",
    );
    assert_bad(&run(&["bench", "triplet", "--trials", "0"], ""), "--trials");
    assert_bad(
        &run(&["bench", "triplet", "--methods", "full,nope"], ""),
        "--methods",
    );
    assert_bad(
        &run(&["bench", "triplet", "--views", "0", "--trials", "2"], ""),
        "views",
    );
}

#[test]
fn bench_triplet_params_file() {
    let f = write_tmp(r#"{"full": {"draws": 4}, "baseline": {"samples": 200}}"#);
    let path = f.path().to_str().unwrap();
    let out = run(&["bench", "triplet", "--trials", "4", "--params", path], "");
    assert!(out.status.success(), "{}", stderr(&out));
    let v = json(&out);
    for m in ["full", "fast", "baseline"] {
        let b = v[m]["brier"].as_f64().unwrap();
        assert!((0.0..=2.0).contains(&b), "{m} brier {b}");
        assert_eq!(v[m]["reliability"].as_array().unwrap().len(), 6);
    }
    let bad = write_tmp(r#"{"full": {"draws": 0}}"#);
    assert_bad(
        &run(
            &["bench", "triplet", "--params", bad.path().to_str().unwrap()],
            "",
        ),
        "--params",
    );
    let junk = write_tmp("{not json");
    assert_bad(
        &run(
            &[
                "bench",
                "triplet",
                "--params",
                junk.path().to_str().unwrap(),
            ],
            "",
        ),
        junk.path().to_str().unwrap(),
    );
}
