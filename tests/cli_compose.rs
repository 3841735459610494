//! CLI tests of `compose-table`, `propagate` and `bench propagation`.
#![allow(clippy::needless_range_loop)]

use crate::common::{json, run, run_ok};
use std::io::Write;

fn write_tmp(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::NamedTempFile::new().expect("temp file");
    f.write_all(text.as_bytes()).expect("write");
    f
}

fn peaked(k: usize) -> Vec<f64> {
    let mut p = vec![0.01; 20];
    p[k] = 1.0 - 0.19;
    p
}

#[test]
fn compose_table_default_is_a_stochastic_tensor() {
    let v = run_ok(&["compose-table"], "");
    assert_eq!(v["box"], serde_json::json!([-2.0, 2.0, -2.0, 3.0]));
    let t = v["table"].as_array().unwrap();
    assert_eq!(t.len(), 20);
    let mut nnz = 0;
    for i in t {
        let i = i.as_array().unwrap();
        assert_eq!(i.len(), 20);
        for j in i {
            let row: Vec<f64> = j
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(row.len(), 20);
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            nnz += row.iter().filter(|&&x| x > 0.0).count();
        }
    }
    assert_eq!(v["nonzeros"].as_u64().unwrap() as usize, nnz);
}

#[test]
fn compose_table_regenerates_deterministically_and_checks_the_box() {
    let a = run(&["compose-table", "--samples", "100", "--seed", "4"], "");
    let b = run(&["compose-table", "--samples", "100", "--seed", "4"], "");
    assert!(a.status.success());
    assert_eq!(json(&a)["table"], json(&b)["table"]);
    assert_eq!(json(&a)["samples"], 100);
    let bad = run(
        &["compose-table", "--samples", "10", "--box", "1,-1,0,1"],
        "",
    );
    assert_eq!(bad.status.code(), Some(2));
    let bad = run(&["compose-table", "--box", "1,2,3"], "");
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}

#[test]
fn propagate_greedy_and_exact_on_one_factor() {
    let p1 = peaked(2);
    let p2 = peaked(6);
    let g = serde_json::json!({
        "nodes": [
            {"id": [1, 2, 3], "prior": p1},
            {"id": [2, 3, 4], "prior": p2},
            {"id": [1, 2, 4], "prior": null}
        ]
    });
    let f = write_tmp(&g.to_string());
    let path = f.path().to_str().unwrap();
    let table = json(&run(&["compose-table"], ""))["table"].clone();
    let t = |i: usize, j: usize, k: usize| table[i][j][k].as_f64().unwrap();
    for method in ["greedy", "exact", "bp"] {
        let out = run(&["propagate", "--graph", path, "--method", method], "");
        assert!(
            out.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v = json(&out);
        let m = v["marginals"].as_array().unwrap();
        assert_eq!(m.len(), 3);
        assert_eq!(m[2]["id"], serde_json::json!([1, 2, 4]));
        // with one factor and a free target the composed marginal is exact for all three
        for k in 0..20 {
            let mut want = 0.0;
            for i in 0..20 {
                for j in 0..20 {
                    want += p1[i] * p2[j] * t(i, j, k);
                }
            }
            let got = m[2]["p"][k].as_f64().unwrap();
            // bp stops at a message change below 1e-6 (damped), the others are exact
            let tol = if method == "bp" { 1e-6 } else { 1e-9 };
            assert!((got - want).abs() < tol, "{method} k={k}: {got} vs {want}");
        }
        if method == "greedy" {
            assert_eq!(v["order"], serde_json::json!([[1, 2, 4]]));
        }
        assert!(v["elapsed_ms"].as_f64().is_some());
    }
}

#[test]
fn propagate_explicit_factors_and_bad_input() {
    let ok = serde_json::json!({
        "nodes": [
            {"id": [1, 2, 3], "prior": peaked(0)},
            {"id": [2, 3, 4], "prior": null},
            {"id": [1, 2, 4], "prior": null}
        ],
        "factors": [{"p1": [1, 2, 3], "p2": [2, 3, 4], "t": [1, 2, 4]}]
    });
    let f = write_tmp(&ok.to_string());
    let out = run(&["propagate", "--graph", f.path().to_str().unwrap()], "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let cases = [
        (
            r#"{"nodes": [{"id": [1,2,3], "prior": [0.5, 0.5]}]}"#,
            "nodes[0].prior",
        ),
        (
            r#"{"nodes": [{"id": [1,2,2], "prior": null}]}"#,
            "nodes[0].id",
        ),
        (
            r#"{"nodes": [{"id": [1,2,3], "prior": [0.1,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0]}]}"#,
            "nodes[0].prior",
        ),
        (
            r#"{"nodes": [{"id": [1,2,3], "prior": null}], "factors": [{"p1": [1,2,3], "p2": [2,3,9], "t": [1,2,9]}]}"#,
            "factors[0]",
        ),
        (r#"{"nodes": [{"id": [1,2,3], "prior": NaN}]}"#, "line 1"),
        (r#"{"nodes": [{"id": [1,2,3]}, {"id": [1,2,3]}]}"#, "twice"),
    ];
    for (text, needle) in cases {
        let f = write_tmp(text);
        let out = run(&["propagate", "--graph", f.path().to_str().unwrap()], "");
        assert_eq!(out.status.code(), Some(2), "{text}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{text}: {err}");
        assert!(out.stdout.is_empty());
    }
    let out = run(&["propagate", "--graph", "/nonexistent/graph.json"], "");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn propagate_exact_refuses_large_graphs() {
    let mut nodes = Vec::new();
    for a in 1..=6u32 {
        for b in 1..=6u32 {
            for c in 1..=6u32 {
                if a != b && a != c && b != c {
                    nodes.push(serde_json::json!({"id": [a, b, c], "prior": null}));
                }
            }
        }
    }
    let f = write_tmp(&serde_json::json!({ "nodes": nodes }).to_string());
    let path = f.path().to_str().unwrap();
    let out = run(&["propagate", "--graph", path, "--method", "exact"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("exact elimination needs"));
    let out = run(&["propagate", "--graph", path, "--method", "greedy"], "");
    assert!(out.status.success());
    assert_eq!(json(&out)["factors"], 360);
}

#[test]
fn bench_propagation_reports_every_method() {
    let args = [
        "bench",
        "propagation",
        "--seed",
        "1",
        "--graphs",
        "3",
        "--max-landmarks",
        "5",
        "--max-exact-nodes",
        "12",
    ];
    let v = run_ok(&args, "");
    for m in ["greedy", "bp"] {
        let s = &v["methods"][m];
        assert_eq!(s["kl"].as_array().unwrap().len(), 3);
        assert_eq!(s["max_abs"].as_array().unwrap().len(), 3);
        assert!(s["argmax_agree"].as_f64().unwrap() <= 1.0);
        assert!(s["ms"].as_f64().is_some());
    }
    assert!(v["exact_ms"].as_f64().is_some());
    assert!(!v["scaling"].as_array().unwrap().is_empty());
    let again = json(&run(&args, ""));
    assert_eq!(
        v["methods"]["greedy"]["kl"],
        again["methods"]["greedy"]["kl"]
    );
}
