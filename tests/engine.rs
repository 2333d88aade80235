//! The engine's run without Python, in every mode (the paper's sampler, the class sampler,
//! quenched events, quenched increments): determinism, resume equality (in pieces and through
//! a saved state), the order of events against a brute force, the class sampler's counts, the
//! checks of a restored state, and runs that cannot progress.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use _core::compression::Stop;
use _core::engine::{Config, Engine};
use _core::error::Error;
use _core::state::{ArrayBuf, ArrayIn, Scalar, ARRAYS};
use _core::tree::IN_SAMPLE;

const MODES: [(&str, &str, &str); 4] = [
    ("paper", "paper", "increments"),
    ("classes", "paper", "increments"),
    ("paper", "quenched", "continuous"),
    ("paper", "quenched", "increments"),
];

fn config((sampler, strength, stepping): (&str, &str, &str), seed: i128) -> Config {
    Config {
        grid: (6, 4),
        m: 4.0,
        a: 3.0,
        seed,
        sampler: sampler.into(),
        strength: strength.into(),
        stepping: Some(stepping.into()),
        ..Config::default()
    }
}

fn until(k: i64) -> Stop {
    Stop::new(Some(k), None, None, None).unwrap()
}

/// The saved state: scalars by name and every array whole.
type Saved = (BTreeMap<String, Scalar>, Vec<(&'static str, ArrayBuf)>);

fn save(e: &Engine) -> Saved {
    let scalars = e
        .state_scalars()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    let arrays = ARRAYS
        .iter()
        .map(|&(name, _)| {
            let n = e.state_len(name).unwrap();
            (name, e.state_chunk(name, 0, n).unwrap())
        })
        .collect();
    (scalars, arrays)
}

fn restore((scalars, arrays): &Saved) -> Result<Engine, Error> {
    let views: BTreeMap<&str, ArrayIn<'_>> = arrays
        .iter()
        .map(|(name, a)| {
            let view = match a {
                ArrayBuf::U8(v) => ArrayIn::U8(v),
                ArrayBuf::U32(v) => ArrayIn::U32(v),
                ArrayBuf::U64(v) => ArrayIn::U64(v),
                ArrayBuf::F64(v) => ArrayIn::F64(v),
            };
            (*name, view)
        })
        .collect();
    Engine::from_state(scalars, &views)
}

#[test]
fn runs_are_deterministic_in_every_mode() {
    for mode in MODES {
        let run = |seed| {
            let mut e = Engine::new(&config(mode, seed)).unwrap();
            e.compress_until(&until(8000), u64::MAX).unwrap();
            save(&e)
        };
        let (a, b, c) = (run(5), run(5), run(6));
        assert_eq!(a, b, "{mode:?}");
        assert_ne!(a.1, c.1, "{mode:?}: another seed, another run");
    }
}

#[test]
fn a_run_in_pieces_or_through_a_saved_state_equals_one_run() {
    for mode in MODES {
        let mut whole = Engine::new(&config(mode, 11)).unwrap();
        let out = whole.compress_until(&until(12_000), u64::MAX).unwrap();
        assert!(out.increments > 10 && out.stopped_by.is_some());

        // one increment per call, as the Python loop drives it
        let mut pieces = Engine::new(&config(mode, 11)).unwrap();
        while pieces
            .compress_until(&until(12_000), 1)
            .unwrap()
            .stopped_by
            .is_none()
        {}
        assert_eq!(save(&pieces), save(&whole), "{mode:?} in pieces");

        // stopped half-way, saved, restored, continued
        let mut first = Engine::new(&config(mode, 11)).unwrap();
        let stop = Stop::new(None, None, Some(out.increments as i64 / 2), None).unwrap();
        first.compress_until(&stop, u64::MAX).unwrap();
        let mut resumed = restore(&save(&first)).unwrap();
        assert_eq!(save(&resumed), save(&first), "{mode:?} restored");
        resumed.compress_until(&until(12_000), u64::MAX).unwrap();
        assert_eq!(save(&resumed), save(&whole), "{mode:?} resumed");
    }
}

/// Quenched events happen in increasing critical stress: the engine's split sequence equals
/// that of a brute force that, before every split, computes σ_c of every in-sample triangle
/// afresh and splits the weakest.
#[test]
fn events_follow_the_brute_force_order() {
    let mode = ("paper", "quenched", "continuous");
    for seed in [1, 2, 3] {
        let mut fast = Engine::new(&config(mode, seed)).unwrap();
        fast.compress_until(&until(24 * 2 + 1200), u64::MAX)
            .unwrap();
        let n = fast.tree().n_in_sample() - 48;
        let mut brute = Engine::new(&config(mode, seed)).unwrap();
        for _ in 0..n {
            let tree = brute.tree();
            let weakest = (0..tree.len() as u32)
                .filter(|&t| tree.flag(t) == IN_SAMPLE)
                .map(|t| (brute.critical_stress(t).unwrap(), t))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .unwrap();
            brute.split(weakest.1).unwrap();
        }
        let seq = |e: &Engine| {
            e.state_chunk("split_sequence", 0, e.state_len("split_sequence").unwrap())
                .unwrap()
        };
        assert_eq!(seq(&fast), seq(&brute), "seed {seed}");
    }
}

/// The class sampler's count per pass is a sum of independent Bernoulli(1 − Ps) draws, one per
/// triangle: over 400 generator seeds (fixed) of the same sample, the mean count lies within 4
/// standard errors of Σ q_t, and the variance within 25 % of Σ q_t (1 − q_t). Afterwards the
/// lists still pass the full check of a restored state.
#[test]
fn class_sampler_counts_have_the_papers_distribution() {
    let mode = ("classes", "paper", "increments");
    let mut grown = Engine::new(&config(mode, 3)).unwrap();
    let mut sigma = grown.initial_stress().unwrap();
    while grown.tree().n_in_sample() < 5000 {
        grown.increment(sigma, u64::MAX).unwrap();
        sigma *= 1.01;
    }
    let tree = grown.tree();
    let q: Vec<f64> = (0..tree.len() as u32)
        .filter(|&t| tree.flag(t) == IN_SAMPLE)
        .map(|t| {
            grown.materials().get(0).fracture_probability(
                tree.size_order(t),
                tree.coordination_of(t),
                sigma,
            )
        })
        .collect();
    let mean: f64 = q.iter().sum();
    let var: f64 = q.iter().map(|p| p * (1.0 - p)).sum();
    let saved = save(&grown);
    let runs = 400;
    let mut counts = Vec::new();
    for s in 0..runs {
        // Another generator: the same sample saved by a run of seed s + 1 (a load checks that
        // the generator is its seed's).
        let mut state = saved.clone();
        let seed = s + 1;
        let words = ChaCha8Rng::seed_from_u64(seed).get_seed();
        let hex: String = words.iter().map(|b| format!("{b:02x}")).collect();
        state.0.insert("seed".into(), Scalar::Int(i128::from(seed)));
        state.0.insert("rng_seed".into(), Scalar::Str(hex));
        let mut e = restore(&state).unwrap();
        let pass = e.pass(sigma, i64::MAX).unwrap();
        assert_eq!(pass.fractured, pass.splits.iter().sum::<u64>());
        counts.push(pass.fractured as f64);
        if s < 5 {
            restore(&save(&e)).unwrap(); // the bookkeeping is still exact
        }
    }
    let m = counts.iter().sum::<f64>() / runs as f64;
    let v = counts.iter().map(|c| (c - m).powi(2)).sum::<f64>() / (runs - 1) as f64;
    assert!(
        (m - mean).abs() < 4.0 * (var / runs as f64).sqrt(),
        "mean {m} vs {mean}"
    );
    assert!((v / var - 1.0).abs() < 0.25, "variance {v} vs {var}");
}

#[test]
fn a_restored_state_is_checked() {
    let mut e = Engine::new(&config(MODES[1], 4)).unwrap();
    e.compress_until(&until(3000), u64::MAX).unwrap();
    let saved = save(&e);
    let edit = |f: &dyn Fn(&mut Saved)| {
        let mut s = saved.clone();
        f(&mut s);
        restore(&s)
    };
    let field = |r: Result<Engine, Error>| match r {
        Err(Error::InvalidState { field, .. }) => field,
        other => panic!("expected an invalid state, got {:?}", other.map(|_| ())),
    };
    assert_eq!(
        field(edit(&|s| {
            s.0.insert("m".into(), Scalar::Float(f64::NAN));
        })),
        "m"
    );
    assert_eq!(
        field(edit(&|s| {
            s.0.insert("grid_i".into(), Scalar::Int(4096));
            s.0.insert("grid_j".into(), Scalar::Int(4096));
        })),
        "grid_flags"
    );
    let dup = |s: &mut Saved| {
        for (name, a) in s.1.iter_mut() {
            match (*name, a) {
                ("class_entries", ArrayBuf::U32(v)) => {
                    let last = *v.last().unwrap();
                    v.extend([last; 20]);
                }
                ("class_lists", ArrayBuf::U64(v)) => *v.last_mut().unwrap() += 20,
                _ => {}
            }
        }
    };
    assert_eq!(field(edit(&dup)), "class sampler lists");
    let cycle = |s: &mut Saved| {
        for (name, a) in s.1.iter_mut() {
            if let (&mut "split_sequence", ArrayBuf::U32(v)) = (name, a) {
                let n = v.len();
                v[n - 1] = v[n - 2]; // a split of an element already split
            }
        }
    };
    assert_eq!(field(edit(&cycle)), "split_sequence");
    assert!(restore(&saved).is_ok());
}

#[test]
fn runs_that_cannot_progress_are_errors() {
    // f = 1 + 2^-52: the stress moves by one unit in the last place per increment.
    let tiny = 1.0 + f64::EPSILON;
    let mut q = Engine::new(&Config {
        factor: tiny,
        ..config(MODES[2], 0)
    })
    .unwrap();
    match q.compress_until(&until(1000), u64::MAX) {
        Err(Error::NoProgress { why }) => assert!(why.contains("raise factor"), "{why}"),
        other => panic!("{:?}", other.map(|_| ())),
    }
    let mut p = Engine::new(&Config {
        factor: tiny,
        ..Config::default()
    })
    .unwrap();
    let far = Stop::new(None, Some(10.0), None, None).unwrap();
    assert!(matches!(
        p.compress_until(&far, u64::MAX),
        Err(Error::NoProgress { .. })
    ));
    assert_eq!(
        p.record().map_or(0, |r| r.len()),
        0,
        "refused before any increment"
    );
}

#[test]
fn sizes_that_would_overflow_are_errors() {
    let e = Engine::new(&Config::default()).unwrap();
    // N(k) = 2(k + z) − 1 beyond 32-bit indices: an error, not a wrapped number
    assert!(matches!(
        e.tree().elements_for(u64::MAX),
        Err(Error::CapacityExceeded { .. })
    ));
    assert!(matches!(
        e.elements_for(1 << 33),
        Err(Error::InvalidParameter { name: "k", .. })
    ));
    assert_eq!(e.elements_for(50).unwrap(), 2 * (50 + 28) - 1);
}

#[test]
fn splits_and_passes_only_before_the_compression() {
    let mut e = Engine::new(&Config::default()).unwrap();
    let leaf = e.tree().leaves().unwrap()[0];
    e.split(leaf).unwrap();
    e.compress_until(&Stop::new(None, None, Some(3), None).unwrap(), u64::MAX)
        .unwrap();
    let leaf = e.tree().leaves().unwrap()[0];
    assert!(matches!(e.split(leaf), Err(Error::WrongState { .. })));
    assert!(matches!(
        e.pass(1.0, i64::MAX),
        Err(Error::WrongState { .. })
    ));
    assert!(matches!(
        e.increment(1.0, u64::MAX),
        Err(Error::WrongState { .. })
    ));
}

/// A state large enough for a load to share its work out over threads (the co-ordination
/// walk, the class sampler's lists; `PARALLEL_FILL_ELEMENTS`) restores to the saved state and
/// continues as the uninterrupted run, and damaged lists are refused naming what the serial
/// checks name.
#[test]
fn a_large_class_sampler_state_restores_on_every_core() {
    let mode = ("classes", "paper", "increments");
    let cfg = Config {
        grid: (5, 5),
        m: 5.0,
        a: 4.0,
        ..config(mode, 0)
    };
    let mut whole = Engine::new(&cfg).unwrap();
    let out = whole.compress_until(&until(150_000), u64::MAX).unwrap();
    let mut first = Engine::new(&cfg).unwrap();
    let stop = Stop::new(None, None, Some(out.increments as i64 - 2), None).unwrap();
    first.compress_until(&stop, u64::MAX).unwrap();
    assert!(first.tree().len() >= _core::split::PARALLEL_FILL_ELEMENTS);
    let saved = save(&first);
    let mut resumed = restore(&saved).unwrap();
    assert_eq!(save(&resumed), saved);
    resumed.compress_until(&until(150_000), u64::MAX).unwrap();
    assert_eq!(save(&resumed), save(&whole));

    let tree = first.tree();
    let at = |name: &str| saved.1.iter().position(|(n, _)| *n == name).unwrap();
    let (li, ei) = (at("class_lists"), at("class_entries"));
    let (ArrayBuf::U64(lists), ArrayBuf::U32(entries)) = (&saved.1[li].1, &saved.1[ei].1) else {
        panic!("class arrays")
    };
    let last = lists.len() / 4 - 1;
    let from = entries.len() - lists[4 * last + 3] as usize;
    let live = entries[from..]
        .iter()
        .copied()
        .find(|&t| {
            tree.flag(t) == IN_SAMPLE
                && tree.size_order(t) as u64 == lists[4 * last] & 0xffff_ffff
                && u64::from(tree.coordination_of(t)) == lists[4 * last + 1]
        })
        .expect("a live member of the last class");
    let refused = |edit: &dyn Fn(&mut Vec<u64>, &mut Vec<u32>), why: &str| {
        let mut s = saved.clone();
        let (mut l, mut e) = (lists.clone(), entries.clone());
        edit(&mut l, &mut e);
        s.1[li].1 = ArrayBuf::U64(l);
        s.1[ei].1 = ArrayBuf::U32(e);
        let err = restore(&s).unwrap_err().to_string();
        assert!(err.contains(why), "{why}: {err}");
    };
    refused(
        &|l, e| {
            e.push(live);
            l[4 * last + 3] += 1;
        },
        &format!("triangle {live} is live twice"),
    );
    refused(
        &|_, e| e[from] = u32::MAX - 1,
        &format!("entry {} is not an element of the sample", u32::MAX - 1),
    );
    refused(
        &|l, _| l[2] += 1,
        &format!(
            "says {} live members, its list holds {}",
            lists[2] + 1,
            lists[2]
        ),
    );
}
