//! `qexplore worlds generate`: writes a valid world file and a one-line summary; the same
//! seed writes the same file; `gen:KIND:SEED[:SIZE]` loads the same world through
//! `--world`; bad input exits 2 with one line on stderr.

use crate::common::{run, run_ok};
use eval::world::World;

fn stderr_line(out: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    err
}

#[test]
fn generate_writes_a_valid_world_and_a_summary() {
    let dir = tempfile::tempdir().unwrap();
    for kind in ["maze", "rooms", "loop", "corridor", "clutter", "open"] {
        let out = dir.path().join(format!("sub/{kind}.json"));
        let out_s = out.to_str().unwrap();
        let v = run_ok(
            &[
                "worlds", "generate", "--kind", kind, "--seed", "3", "--size", "15", "--out", out_s,
            ],
            "",
        );
        let text = std::fs::read_to_string(&out).unwrap();
        assert!(text.contains("\n  \"name\""), "not pretty JSON");
        let w = World::from_json(&text).unwrap();
        assert_eq!(v["world"], format!("{kind}-s3-15m"));
        assert_eq!(w.name, format!("{kind}-s3-15m"));
        assert_eq!(v["kind"], kind);
        assert_eq!(v["seed"], 3);
        assert_eq!(v["size"], 15.0);
        assert_eq!(v["landmarks"], w.landmarks.len());
        assert_eq!(v["obstacles"], w.obstacles.len());
        assert_eq!(v["reachable_landmarks"], w.landmarks.len());
        assert_eq!(v["out"], out_s);
        // The same world by name.
        assert_eq!(
            eval::worldgen::load(&format!("gen:{kind}:3:15")).unwrap(),
            w
        );
    }
}

#[test]
fn same_seed_same_file_and_default_size() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.json");
    let b = dir.path().join("b.json");
    let svg = dir.path().join("w.svg");
    for (p, extra) in [(&a, true), (&b, false)] {
        let mut args = vec![
            "worlds",
            "generate",
            "--kind",
            "rooms",
            "--seed",
            "9",
            "--out",
            p.to_str().unwrap(),
        ];
        if extra {
            args.extend(["--svg", svg.to_str().unwrap()]);
        }
        let v = run_ok(&args, "");
        assert_eq!(v["size"], 20.0);
        assert_eq!(v["world"], "rooms-s9-20m");
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
}

#[test]
fn generated_world_runs_through_plan() {
    // Any --world option accepts gen:KIND:SEED[:SIZE]. The PRM finds a path from the
    // start to beside the landmark farthest from it (0.35 m off its centre, which the
    // landmark's 0.45 m of clear space keeps free).
    for spec in ["gen:corridor:2:12", "gen:rooms:5:14", "gen:maze:6:12"] {
        let w = eval::worldgen::load(spec).unwrap();
        let far = w
            .landmarks
            .iter()
            .max_by(|a, b| {
                let d = |l: &&eval::world::Landmark| (l.x - w.start.x).hypot(l.y - w.start.y);
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        let from = format!("{},{}", w.start.x, w.start.y);
        let to = format!("{},{}", far.x + 0.35, far.y);
        let v = run_ok(&["plan", "--world", spec, "--from", &from, "--to", &to], "");
        assert_eq!(v["world"], w.name);
        assert!(v["length"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w.json");
    let out_s = out.to_str().unwrap();
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    let unwritable = blocker.join("w.json");
    let params = dir.path().join("p.json");
    std::fs::write(&params, r#"{"min_passage": 0.5}"#).unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--kind", "cave", "--seed", "1", "--out", out_s],
            "cave",
        ),
        (
            vec![
                "--kind", "maze", "--seed", "1", "--size", "7", "--out", out_s,
            ],
            "--size",
        ),
        (
            vec![
                "--kind", "maze", "--seed", "1", "--size", "61", "--out", out_s,
            ],
            "--size",
        ),
        (
            vec![
                "--kind",
                "maze",
                "--seed",
                "1",
                "--out",
                unwritable.to_str().unwrap(),
            ],
            "--out",
        ),
        (
            vec![
                "--kind",
                "maze",
                "--seed",
                "1",
                "--params",
                params.to_str().unwrap(),
                "--out",
                out_s,
            ],
            "min_passage",
        ),
    ];
    for (args, needle) in cases {
        let mut full = vec!["worlds", "generate"];
        full.extend(args.iter().copied());
        let o = run(&full, "");
        assert_eq!(o.status.code(), Some(2), "{full:?}");
        let line = stderr_line(&o);
        assert!(line.contains(needle), "{full:?}: {line}");
        assert!(o.stdout.is_empty());
    }
    assert!(!out.exists());
    // And through --world.
    let o = run(
        &[
            "plan",
            "--world",
            "gen:maze:1:99",
            "--from",
            "1,1",
            "--to",
            "2,2",
        ],
        "",
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr_line(&o).contains("size"));
}
