//! Tests of the propagation methods against the test vectors and each other.

#![allow(clippy::needless_range_loop)]

use super::*;

/// The test-vectors potential: ∝ 4(a−1)+2(b−1)+c for a, b, c ∈ {1, 2}.
fn tv_potential() -> Arc<Potential> {
    let mut d = Vec::new();
    for a in 0..2 {
        for b in 0..2 {
            for c in 0..2 {
                d.push((4 * a + 2 * b + c + 1) as f64 / 36.0);
            }
        }
    }
    Arc::new(Potential::new(2, 3, d).unwrap())
}

fn graph2() -> Model {
    let mut m = Model::new(2);
    let pot = m.add_potential(tv_potential()).unwrap();
    let priors: [Option<[f64; 2]>; 9] = [
        Some([0.2, 0.8]),
        Some([0.25, 0.75]),
        None,
        Some([1.0, 0.0]),
        None,
        None,
        None,
        None,
        None,
    ];
    for p in &priors {
        m.add_var(p.as_ref().map(|p| &p[..])).unwrap();
    }
    for f in [[1, 2, 3], [2, 3, 4], [3, 4, 5], [5, 6, 7], [4, 5, 8]] {
        let v: Vec<usize> = f.iter().map(|x| x - 1).collect();
        m.add_factor(&v, pot).unwrap();
    }
    m
}

fn graph1() -> Model {
    let mut m = Model::new(2);
    let pot = m.add_potential(tv_potential()).unwrap();
    m.add_var(Some(&[0.2, 0.8])).unwrap();
    m.add_var(Some(&[0.7, 0.3])).unwrap();
    m.add_var(None).unwrap();
    m.add_factor(&[0, 1, 2], pot).unwrap();
    m
}

#[test]
fn vector1_greedy_and_exact() {
    let m = graph1();
    let g = greedy(&m).unwrap();
    assert!((g.marginals[2][0] - 0.4528).abs() < 5e-5);
    assert_eq!(g.marginals[0], vec![0.2, 0.8]);
    let e = exact(&m, &ExactParams::default()).unwrap();
    let want = [0.0792, 0.6208, 0.4528];
    for v in 0..3 {
        assert!(
            (e.marginals[v][0] - want[v]).abs() < 5e-5,
            "{v}: {:?}",
            e.marginals[v]
        );
    }
}

#[test]
fn vector2_greedy_isc_decay_exact() {
    let m = graph2();
    let g = greedy(&m).unwrap();
    let want = [
        0.2000, 0.2500, 0.2143, 1.0000, 0.3000, 0.4057, 0.4545, 0.4138, 0.5000,
    ];
    let want_isc = [
        0.2781, 0.1887, 0.2504, 1.0, 0.1187, 0.0258, 0.0060, 0.0216, 0.0,
    ];
    for v in 0..9 {
        assert!((g.marginals[v][0] - want[v]).abs() < 5e-5, "greedy {v}");
        assert!(
            (isc_of(&g.marginals[v]) - want_isc[v]).abs() < 5e-5,
            "isc {v}"
        );
    }
    assert!(!g.reached[8]);
    let init: Vec<Option<f64>> = (0..9).map(|v| m.prior(v).map(isc_of)).collect();
    let d = decay(&m, &init, 0.5).unwrap();
    let want_d = [
        0.2781, 0.1887, 0.5, 1.0, 0.5625, 0.28125, 0.3164, 0.5859, 0.0,
    ];
    for v in 0..9 {
        assert!(
            (d.level[v] - want_d[v]).abs() < 5e-5,
            "decay {v}: {}",
            d.level[v]
        );
    }
    let e = exact(&m, &ExactParams::default()).unwrap();
    let want_e = [
        0.1058, 0.0857, 0.1560, 1.0000, 0.1138, 0.4091, 0.4545, 0.4177, 0.5000,
    ];
    let b = brute_force(&m, 1 << 20).unwrap();
    for v in 0..9 {
        assert!((e.marginals[v][0] - want_e[v]).abs() < 5e-5, "exact {v}");
        for x in 0..2 {
            assert!((e.marginals[v][x] - b.marginals[v][x]).abs() < 1e-12);
        }
    }
    // loopy BP on this tree-like graph: closer to exact than greedy
    let bp = loopy_bp(&m, &BpParams::default()).unwrap();
    let err = |mm: &Marginals| {
        (0..9)
            .map(|v| (mm.marginals[v][0] - e.marginals[v][0]).abs())
            .fold(0.0, f64::max)
    };
    assert!(err(&bp) < err(&g), "bp {} greedy {}", err(&bp), err(&g));
}

#[test]
fn exact_refuses_past_limit() {
    let m = graph2();
    let r = exact(
        &m,
        &ExactParams {
            max_factor_entries: 2,
            ..ExactParams::default()
        },
    );
    assert!(matches!(r, Err(QmapError::TooLarge { .. })));
}

#[test]
fn exact_matches_brute_force_on_random_loopy_models() {
    use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for trial in 0..30 {
        let n = 3;
        let nv = 6;
        let mut m = Model::new(n);
        let dense: Vec<f64> = (0..27)
            .map(|_| {
                if rng.random::<f64>() < 0.3 {
                    0.0
                } else {
                    rng.random::<f64>()
                }
            })
            .collect();
        let pot = m
            .add_potential(Arc::new(Potential::new(n, 3, dense).unwrap()))
            .unwrap();
        let pair: Vec<f64> = (0..9).map(|_| rng.random::<f64>()).collect();
        let pot2 = m
            .add_potential(Arc::new(Potential::new(n, 2, pair).unwrap()))
            .unwrap();
        for _ in 0..nv {
            if rng.random::<f64>() < 0.4 {
                let p: Vec<f64> = (0..n).map(|_| rng.random::<f64>() + 0.01).collect();
                m.add_var(Some(&p)).unwrap();
            } else {
                m.add_var(None).unwrap();
            }
        }
        for _ in 0..5 {
            let mut vs: Vec<usize> = Vec::new();
            while vs.len() < 3 {
                let v = rng.random_range(0..nv);
                if !vs.contains(&v) {
                    vs.push(v);
                }
            }
            m.add_factor(&vs, pot).unwrap();
        }
        m.add_factor(&[0, 1], pot2).unwrap();
        let b = match brute_force(&m, 1 << 20) {
            Ok(b) => b,
            Err(QmapError::Inconsistent(_)) => {
                assert!(matches!(
                    exact(&m, &ExactParams::default()),
                    Err(QmapError::Inconsistent(_))
                ));
                continue;
            }
            Err(e) => panic!("{e}"),
        };
        let e = exact(&m, &ExactParams::default()).unwrap();
        for v in 0..nv {
            for x in 0..n {
                assert!(
                    (e.marginals[v][x] - b.marginals[v][x]).abs() < 1e-9,
                    "trial {trial}"
                );
            }
        }
    }
}

#[test]
fn message_matches_dense_definition() {
    let pot = tv_potential();
    let a = [0.3, 0.7];
    let b = [0.6, 0.4];
    let c = [0.1, 0.9];
    let ins = [Some(&a[..]), Some(&b[..]), Some(&c[..])];
    for t in 0..3 {
        let mut out = [0.0; 2];
        pot.message(&ins, t, &mut out).unwrap();
        let mut want = [0.0; 2];
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    let x = [i, j, k];
                    let mut w = pot.dense()[i * 4 + j * 2 + k];
                    for (p, v) in [a, b, c].iter().enumerate() {
                        if p != t {
                            w *= v[x[p]];
                        }
                    }
                    want[x[t]] += w;
                }
            }
        }
        assert!((out[0] - want[0]).abs() < 1e-15 && (out[1] - want[1]).abs() < 1e-15);
        // one uniform input
        for u in (0..3).filter(|&u| u != t) {
            let mut ins2 = ins;
            ins2[u] = None;
            let mut ins3 = ins;
            let half = [0.5, 0.5];
            ins3[u] = Some(&half[..]);
            let (mut o2, mut o3) = ([0.0; 2], [0.0; 2]);
            pot.message(&ins2, t, &mut o2).unwrap();
            pot.message(&ins3, t, &mut o3).unwrap();
            assert!((o2[0] / (o2[0] + o2[1]) - o3[0] / (o3[0] + o3[1])).abs() < 1e-15);
        }
    }
}
