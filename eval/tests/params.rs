//! Parameter documents: strict reading (an unknown field at any depth, a value of the
//! wrong type, each named by its full path) and mutations of the defaults (every numeric
//! leaf set to 0, negative, tiny, huge or beyond any range): each is either refused with
//! an error naming the field, or a short exploration with it runs without a fault.

use eval::error::EvalError;
use eval::explore::{ExploreParams, PolicyKind, run_exploration};
use eval::params::{from_json_str, from_value_at};
use eval::world::World;
use proptest::prelude::*;
use serde_json::Value;

/// The defaults as the JSON document `--print-params` writes.
fn defaults() -> Value {
    serde_json::to_value(ExploreParams::default()).unwrap()
}

/// Every scalar leaf (number or boolean) of `v` with its path (`a.b`, `a.b[2]`).
fn leaves(v: &Value, path: &str, out: &mut Vec<(String, Value)>) {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                leaves(x, &join(k), out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                leaves(x, &format!("{path}[{i}]"), out);
            }
        }
        Value::Number(_) | Value::Bool(_) => out.push((path.to_string(), v.clone())),
        _ => {}
    }
}

/// Every object (struct) of `v` with its path ("" for the root).
fn objects(v: &Value, path: &str, out: &mut Vec<String>) {
    if let Value::Object(m) = v {
        out.push(path.to_string());
        for (k, x) in m {
            let p = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            objects(x, &p, out);
        }
    }
}

/// The value at `path` in `v`, mutable.
fn at<'a>(v: &'a mut Value, path: &str) -> &'a mut Value {
    let mut cur = v;
    for part in path.split('.') {
        let (key, idx) = match part.split_once('[') {
            Some((k, rest)) => (
                k,
                Some(rest.trim_end_matches(']').parse::<usize>().unwrap()),
            ),
            None => (part, None),
        };
        if !key.is_empty() {
            cur = cur.get_mut(key).unwrap();
        }
        if let Some(i) = idx {
            cur = cur.get_mut(i).unwrap();
        }
    }
    cur
}

/// The replacement values tried at a leaf: zero, negative, tiny, huge, beyond every range
/// (the nearest JSON has to NaN or infinity), a fraction where a count is wanted, the
/// other boolean.
fn mutations(original: &Value) -> Vec<Value> {
    match original {
        Value::Bool(b) => vec![Value::Bool(!b)],
        _ => [
            "0",
            "-1",
            "-0.5",
            "1e-300",
            "0.5",
            "1000000000",
            "1e308",
            "-1e308",
        ]
        .iter()
        .map(|t| serde_json::from_str(t).unwrap())
        .collect(),
    }
}

/// The part of a dotted path before its last field (`a.b` for `a.b.c`, `a.b` for
/// `a.b[1]`).
fn parent(path: &str) -> &str {
    let cut = path.rfind(['.', '[']).unwrap_or(0);
    &path[..cut]
}

/// Does an error about `field` name the fault of a mutation at `leaf`? It must name the
/// leaf itself, a struct that contains it (a field the core sets itself), or a sibling
/// (a constraint between two fields, such as `max_lookahead >= min_lookahead`).
fn names(field: &str, leaf: &str) -> bool {
    field == leaf
        || leaf.starts_with(&format!("{field}."))
        || leaf.starts_with(&format!("{field}["))
        || parent(field) == parent(leaf)
}

/// Read a mutated document and validate it: `Ok(params)` if accepted, or the name check
/// of the refusal (panicking with the message when it does not name `leaf`).
fn read_and_validate(doc: Value, leaf: &str) -> Option<ExploreParams> {
    let params: ExploreParams = match from_value_at(doc, "") {
        Ok(p) => p,
        Err(msg) => {
            assert!(
                msg.starts_with(&format!("{leaf}:")),
                "the parse error for {leaf} names another path: {msg}"
            );
            return None;
        }
    };
    match params.validate() {
        Ok(()) => Some(params),
        Err(EvalError::InvalidParam { field, .. } | EvalError::NonFinite { field }) => {
            assert!(
                names(&field, leaf),
                "a mutation of {leaf} was refused as {field}"
            );
            None
        }
        Err(other) => panic!("a mutation of {leaf} gave a fault that names no field: {other}"),
    }
}

#[test]
fn every_unknown_field_is_refused_with_its_path() {
    let mut structs = Vec::new();
    objects(&defaults(), "", &mut structs);
    assert!(structs.len() > 20, "{structs:?}");
    for path in structs {
        let mut doc = defaults();
        at_object(&mut doc, &path).insert("typo_field".into(), Value::from(1));
        let want = if path.is_empty() {
            "typo_field".to_string()
        } else {
            format!("{path}.typo_field")
        };
        let Err(err) = from_value_at::<ExploreParams>(doc, "") else {
            panic!("an unknown field in `{path}` was accepted");
        };
        assert!(
            err.starts_with(&format!("{want}: unknown field")),
            "{want}: {err}"
        );
    }
}

fn at_object<'a>(v: &'a mut Value, path: &str) -> &'a mut serde_json::Map<String, Value> {
    let v = if path.is_empty() { v } else { at(v, path) };
    v.as_object_mut().unwrap()
}

#[test]
fn wrong_types_and_malformed_json_are_named() {
    let err =
        from_json_str::<ExploreParams>(r#"{"sim": {"odom": {"rot_per_m": "x"}}}"#).unwrap_err();
    assert!(err.starts_with("sim.odom.rot_per_m: invalid type"), "{err}");
    let err =
        from_json_str::<ExploreParams>(r#"{"nbv": {"gain": {"outer_samples": -3}}}"#).unwrap_err();
    assert!(
        err.starts_with("nbv.gain.outer_samples: invalid value"),
        "{err}"
    );
    let err = from_json_str::<ExploreParams>(r#"{"max_steps": 2"#).unwrap_err();
    assert!(err.contains("line 1"), "{err}");
    // The defaults and an empty document read back to the defaults.
    let text = serde_json::to_string(&ExploreParams::default()).unwrap();
    assert_eq!(
        from_json_str::<ExploreParams>(&text).unwrap(),
        ExploreParams::default()
    );
    assert_eq!(
        from_json_str::<ExploreParams>("{}").unwrap(),
        ExploreParams::default()
    );
}

#[test]
fn every_mutation_of_a_leaf_is_accepted_or_refused_by_name() {
    let mut all = Vec::new();
    leaves(&defaults(), "", &mut all);
    assert!(all.len() > 100, "{}", all.len());
    let (mut accepted, mut refused) = (0, 0);
    for (leaf, original) in &all {
        for m in mutations(original) {
            let mut doc = defaults();
            *at(&mut doc, leaf) = m;
            match read_and_validate(doc, leaf) {
                Some(_) => accepted += 1,
                None => refused += 1,
            }
        }
    }
    assert!(
        accepted > 0 && refused > 0,
        "{accepted} accepted, {refused} refused"
    );
}

/// Cases of the exploration property: each accepted case is a short run in a debug
/// build, so few by default (`PROPTEST_CASES` raises it).
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(12)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// A mutation that validation accepts runs: a short exploration (two decisions, at
    /// most 300 cycles) on the arena ends without an error or a panic.
    #[test]
    fn an_accepted_mutation_explores_without_a_fault(
        leaf_pick in any::<prop::sample::Index>(),
        value_pick in any::<prop::sample::Index>(),
        policy in prop::sample::select(vec![PolicyKind::Nbv, PolicyKind::Frontier, PolicyKind::Random]),
        seed in 0u64..4,
    ) {
        let mut all = Vec::new();
        leaves(&defaults(), "", &mut all);
        let (leaf, original) = leaf_pick.get(&all).clone();
        let m = value_pick.get(&mutations(&original)).clone();
        let mut doc = defaults();
        *at(&mut doc, &leaf) = m.clone();
        if let Some(mut params) = read_and_validate(doc, &leaf) {
            params.core.max_steps = Some(2);
            params.core.max_ticks = Some(300);
            let world = World::builtin("arena").unwrap();
            let rec = run_exploration(&world, policy, seed, &params, &mut |_| {});
            prop_assert!(rec.is_ok(), "{leaf} = {m}: {}", rec.unwrap_err());
            let rec = rec.unwrap();
            prop_assert!(rec.estimates.iter().all(|e| e.p.iter().all(|p| p.is_finite())));
        }
    }
}

/// Every accepted mutation of every leaf, each a short exploration with every policy:
/// the exhaustive form of the property above (about a thousand runs: run it in a
/// release build, `cargo test --release -p eval --test lib -- --ignored
/// every_accepted_mutation`). Collects every fault before failing.
#[test]
#[ignore = "a thousand short explorations: run in a release build"]
fn every_accepted_mutation_explores_without_a_fault() {
    let mut all = Vec::new();
    leaves(&defaults(), "", &mut all);
    let world = World::builtin("arena").unwrap();
    let mut faults = Vec::new();
    for (leaf, original) in &all {
        for m in mutations(original) {
            let mut doc = defaults();
            *at(&mut doc, leaf) = m.clone();
            let Some(mut params) = read_and_validate(doc, leaf) else {
                continue;
            };
            params.core.max_steps = Some(2);
            params.core.max_ticks = Some(300);
            for policy in PolicyKind::ALL {
                let r = std::panic::catch_unwind(|| {
                    run_exploration(&world, policy, 1, &params, &mut |_| {})
                });
                match r {
                    Ok(Ok(_)) => {}
                    Ok(Err(e)) => faults.push(format!("{leaf} = {m} ({policy:?}): {e}")),
                    Err(_) => faults.push(format!("{leaf} = {m} ({policy:?}): panicked")),
                }
            }
        }
    }
    assert!(
        faults.is_empty(),
        "{} faults:\n{}",
        faults.len(),
        faults.join("\n")
    );
}
