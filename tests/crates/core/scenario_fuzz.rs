//! Property tests of scenario loading: [`Scenario::from_toml`] never panics on any text, and
//! a scenario it accepts compiles and simulates (on a short horizon) without panicking.
//!
//! Two kinds of input: arbitrary text (random strings, random bytes read as lossy UTF-8, a
//! preset's TOML with random character edits), and structure-aware mutations of the presets'
//! TOML tables (random leaves replaced by random values of random types, keys deleted,
//! unknown keys added, the reference switched to an explicit segment list).
//!
//! Core bugs that these tests found (unbounded magnitudes, overflowing plan durations,
//! unbounded laps) are fixed in the scenario validation; the tests at the end pin each with
//! its minimal input.
//!
//! Why this file is long: property tests over every section of the scenario format; each
//! property is short.

use proptest::prelude::*;
use stc_core::{preset, simulate, RunReport, Scenario, PRESET_NAMES};
use std::cell::RefCell;
use std::panic::{self, AssertUnwindSafe};
use toml::{Table, Value};

// --- Panics: caught, and compared with the known core bugs -------------------------------------

thread_local! {
    /// Where the last panic of this thread happened, while [`catching`] runs.
    static PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
    static CATCHING: RefCell<bool> = const { RefCell::new(false) };
}

/// Runs `f`, turning a panic into `Err("file:line: message")` (printed by nobody).
fn catching<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let default = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            if CATCHING.with(|c| *c.borrow()) {
                let at = info.location().map(|l| format!("{}:{}", l.file(), l.line()));
                let msg = info
                    .payload()
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| info.payload().downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                PANIC.with(|p| *p.borrow_mut() = Some(format!("{}: {msg}", at.unwrap_or_default())));
            } else {
                default(info);
            }
        }));
    });
    CATCHING.with(|c| *c.borrow_mut() = true);
    let r = panic::catch_unwind(AssertUnwindSafe(f));
    CATCHING.with(|c| *c.borrow_mut() = false);
    r.map_err(|_| PANIC.with(|p| p.borrow_mut().take()).unwrap_or_default())
}

// --- Arbitrary text ------------------------------------------------------------------------------

/// A preset's TOML with random character-level edits.
fn edited_preset() -> impl Strategy<Value = String> {
    (
        0..PRESET_NAMES.len(),
        proptest::collection::vec((any::<usize>(), 0..3u8, any::<char>()), 1..8),
    )
        .prop_map(|(p, edits)| {
            let mut chars: Vec<char> = preset(PRESET_NAMES[p]).unwrap().to_toml().chars().collect();
            for (at, op, c) in edits {
                let i = at % (chars.len() + 1);
                match op {
                    0 => chars.insert(i, c),
                    1 if i < chars.len() => {
                        chars.remove(i);
                    }
                    _ if i < chars.len() => chars[i] = c,
                    _ => {}
                }
            }
            chars.into_iter().collect()
        })
}

fn arbitrary_text() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<String>(),
        proptest::collection::vec(any::<u8>(), 0..512).prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        edited_preset(),
    ]
}

// --- Structure-aware mutations -------------------------------------------------------------------

/// The tables mutated: every preset, and the realistic-plant example scenario (which has a
/// `[plant]` section).
fn seed_tables() -> Vec<Table> {
    let mut texts: Vec<String> = PRESET_NAMES
        .iter()
        .map(|n| preset(n).unwrap().to_toml())
        .collect();
    texts.push(include_str!("../../../scenarios/p3dx-experiment.toml").to_string());
    texts.iter().map(|t| t.parse::<Table>().unwrap()).collect()
}

fn wild_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MAX),
            Just(f64::MIN),
            Just(f64::MIN_POSITIVE),
            Just(1e300),
            Just(-1e300),
            Just(1e-300),
            Just(0.0),
            Just(-0.0),
            Just(-1.0),
        ],
        // Every order of magnitude, both signs; the plausible ones more often.
        (-320i32..320, any::<bool>(), 1.0..10.0f64)
            .prop_map(|(e, neg, m)| if neg { -m } else { m } * 10f64.powi(e)),
        (-7i32..13, 1.0..10.0f64).prop_map(|(e, m)| m * 10f64.powi(e)),
        -100.0..100.0f64,
        any::<f64>(),
    ]
}

fn wild_int() -> impl Strategy<Value = i64> {
    // No values between a few thousand and u32::MAX: an eight's `laps` in that range used to
    // ask for billions of segments (see the `laps` test below); kept out so that a regression
    // fails that test instead of exhausting memory.
    prop_oneof![
        Just(i64::MIN),
        Just(i64::MAX),
        Just(u32::MAX as i64 + 1),
        Just(-1i64),
        Just(0i64),
        Just(1i64),
        -5..60i64,
        any::<i64>().prop_filter("not a huge u32", |v| !(5_000..=u32::MAX as i64).contains(v)),
    ]
}

fn wild_string() -> impl Strategy<Value = String> {
    prop_oneof![
        proptest::sample::select(vec![
            "",
            " ",
            "lyapunov",
            "periodic",
            "continuous",
            "error",
            "eight",
            "circle",
            "line",
            "target",
            "segments",
            "supervised",
            "approach",
            "track",
            "clockwise",
            "counter-clockwise",
            "nan",
            "inf",
            "1.0",
            "x",
        ])
        .prop_map(str::to_string),
        any::<String>(),
    ]
}

fn scalar() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => wild_float().prop_map(Value::Float),
        3 => wild_int().prop_map(Value::Integer),
        2 => wild_string().prop_map(Value::String),
        1 => any::<bool>().prop_map(Value::Boolean),
        1 => Just(Value::Datetime("1979-05-27T07:32:00Z".parse().unwrap())),
    ]
}

/// A random value of a random type: scalars, arrays, small tables.
fn wild_value() -> impl Strategy<Value = Value> {
    scalar().prop_recursive(2, 8, 4, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            proptest::collection::vec((wild_key(), inner), 0..4)
                .prop_map(|kv| Value::Table(kv.into_iter().collect())),
        ]
    })
}

/// Keys the scenario knows somewhere, and unknown ones.
fn wild_key() -> impl Strategy<Value = String> {
    prop_oneof![
        proptest::sample::select(vec![
            "x",
            "y",
            "theta",
            "v",
            "w",
            "duration_s",
            "speed",
            "radius",
            "laps",
            "shape",
            "rule",
            "v0",
            "seed",
            "min_interval_s",
            "max_interval_s",
            "limits",
            "v_max",
        ])
        .prop_map(str::to_string),
        "[a-z_]{1,12}".prop_map(|k| format!("bogus_{k}")),
    ]
}

/// One edit of a scenario table; `pick` chooses the place among the candidates.
#[derive(Clone, Debug)]
enum Edit {
    /// Replace a leaf by a random value of the same type (float, integer, string, bool).
    Perturb {
        pick: usize,
        float: f64,
        int: i64,
        string: String,
        boolean: bool,
    },
    /// Replace a leaf (a value that is not a table) by `value`.
    Replace { pick: usize, value: Value },
    /// Delete a key (leaf or table) or an array element.
    Delete { pick: usize },
    /// Add `key = value` to a table.
    Add { pick: usize, key: String, value: Value },
    /// Turn the reference into an explicit list of segments `(duration_s, v, w)`.
    Segments { segments: Vec<(f64, f64, f64)> },
    /// Add an optional key the scenario knows (guards of the trigger).
    Optional { which: usize, value: Value },
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        8 => (any::<usize>(), wild_float(), wild_int(), wild_string(), any::<bool>()).prop_map(
            |(pick, float, int, string, boolean)| Edit::Perturb {
                pick,
                float,
                int,
                string,
                boolean,
            }
        ),
        3 => (any::<usize>(), wild_value()).prop_map(|(pick, value)| Edit::Replace { pick, value }),
        2 => any::<usize>().prop_map(|pick| Edit::Delete { pick }),
        1 => (any::<usize>(), wild_key(), wild_value()).prop_map(|(pick, key, value)| Edit::Add { pick, key, value }),
        1 => proptest::collection::vec((wild_float(), wild_float(), wild_float()), 0..4)
            .prop_map(|segments| Edit::Segments { segments }),
        1 => (0..2usize, wild_value()).prop_map(|(which, value)| Edit::Optional { which, value }),
    ]
}

/// A path into a TOML document.
#[derive(Clone, Debug)]
enum Step {
    Key(String),
    Index(usize),
}

/// Every path below `v`: `(path, is_table)`.
fn paths(v: &Value, prefix: &mut Vec<Step>, out: &mut Vec<(Vec<Step>, bool)>) {
    match v {
        Value::Table(t) => {
            for (k, child) in t {
                prefix.push(Step::Key(k.clone()));
                out.push((prefix.clone(), child.is_table()));
                paths(child, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                prefix.push(Step::Index(i));
                out.push((prefix.clone(), child.is_table()));
                paths(child, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn get_mut<'a>(v: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, s| match (s, v) {
        (Step::Key(k), Value::Table(t)) => t.get_mut(k),
        (Step::Index(i), Value::Array(a)) => a.get_mut(*i),
        _ => None,
    })
}

fn apply(doc: &mut Value, edit: &Edit) {
    let mut all = Vec::new();
    paths(doc, &mut Vec::new(), &mut all);
    let tables: Vec<Vec<Step>> = std::iter::once(Vec::new())
        .chain(all.iter().filter(|(_, t)| *t).map(|(p, _)| p.clone()))
        .collect();
    let leaves: Vec<&Vec<Step>> = all.iter().filter(|(_, t)| !t).map(|(p, _)| p).collect();
    match edit {
        Edit::Perturb {
            pick,
            float,
            int,
            string,
            boolean,
        } if !leaves.is_empty() => {
            if let Some(v) = get_mut(doc, leaves[pick % leaves.len()]) {
                match v {
                    Value::Float(f) => *f = *float,
                    Value::Integer(i) => *i = *int,
                    Value::String(s) => s.clone_from(string),
                    Value::Boolean(b) => *b = *boolean,
                    _ => {}
                }
            }
        }
        Edit::Replace { pick, value } if !leaves.is_empty() => {
            if let Some(v) = get_mut(doc, leaves[pick % leaves.len()]) {
                *v = value.clone();
            }
        }
        Edit::Delete { pick } if !all.is_empty() => {
            let (path, _) = &all[pick % all.len()];
            let (last, parent) = path.split_last().expect("non-empty path");
            match (get_mut(doc, parent), last) {
                (Some(Value::Table(t)), Step::Key(k)) => {
                    t.remove(k);
                }
                (Some(Value::Array(a)), Step::Index(i)) => {
                    a.remove(*i);
                }
                _ => {}
            }
        }
        Edit::Add { pick, key, value } => {
            if let Some(Value::Table(t)) = get_mut(doc, &tables[pick % tables.len()]) {
                t.insert(key.clone(), value.clone());
            }
        }
        Edit::Segments { segments } => {
            if let Some(Value::Table(r)) = get_mut(doc, &[Step::Key("reference".into())]) {
                r.insert("shape".into(), Value::String("segments".into()));
                for k in [
                    "radius",
                    "speed",
                    "laps",
                    "arcs_per_loop",
                    "duration_s",
                    "direction",
                    "at",
                ] {
                    r.remove(k);
                }
                let list = segments
                    .iter()
                    .map(|&(duration_s, v, w)| {
                        let mut s = Table::new();
                        s.insert("duration_s".into(), Value::Float(duration_s));
                        s.insert("v".into(), Value::Float(v));
                        s.insert("w".into(), Value::Float(w));
                        Value::Table(s)
                    })
                    .collect();
                r.insert("segments".into(), Value::Array(list));
                if !r.contains_key("start") {
                    r.insert(
                        "start".into(),
                        "x = 0.0\ny = 0.0\ntheta = 0.0".parse::<Table>().unwrap().into(),
                    );
                }
            }
        }
        Edit::Optional { which, value } => {
            if let Some(Value::Table(t)) = get_mut(doc, &[Step::Key("trigger".into())]) {
                let key = ["min_interval_s", "max_interval_s"][*which];
                t.insert(key.into(), value.clone());
            }
        }
        _ => {}
    }
}

/// A seed table with the edits applied, as TOML text.
fn mutated_scenario() -> impl Strategy<Value = String> {
    (0..PRESET_NAMES.len() + 1, proptest::collection::vec(edit(), 1..4)).prop_map(|(seed, edits)| {
        let mut doc = Value::Table(seed_tables().swap_remove(seed));
        for e in &edits {
            apply(&mut doc, e);
        }
        // Serialising can fail (e.g. a table after a value in an array); fall back to the
        // `Display` of the value, which is still TOML-like text worth parsing.
        toml::to_string(&doc).unwrap_or_else(|_| doc.to_string())
    })
}

// --- The checks ----------------------------------------------------------------------------------

/// What an accepted scenario must satisfy: it compiles, and on a 1 s horizon (cheap settings
/// where the scenario's own would be slow) it simulates without panicking. Returns the
/// report if the short run is valid and finished.
fn check_accepted(s: &Scenario) -> Result<Option<RunReport>, TestCaseError> {
    prop_assert!(
        s.compile().is_ok(),
        "from_toml accepted a scenario that does not compile"
    );
    let mut short = s.clone();
    short.horizon_s = 1.0;
    short.metric_step_s = 0.001;
    short.plant_step_s = 0.001;
    // Bound the work: a scan step and a period of at least 1 ms, at most 5000 updates.
    short.trigger.scan_step_s = short.trigger.scan_step_s.max(0.001);
    short.trigger.period_s = short.trigger.period_s.max(0.001);
    short.trigger.max_updates = short.trigger.max_updates.min(5_000);
    let Ok(spec) = short.compile() else {
        return Ok(None);
    };
    match catching(|| simulate(&spec)) {
        Ok(Ok(report)) => Ok(Some(report)),
        Ok(Err(_)) => Ok(None),
        Err(p) => Err(TestCaseError::fail(format!(
            "simulate panicked: {p}\n{}",
            short.to_toml()
        ))),
    }
}

/// `from_toml`, failing the test case on a panic.
fn load(text: &str) -> Result<Option<Result<Scenario, stc_core::ScenarioError>>, TestCaseError> {
    match catching(|| Scenario::from_toml(text)) {
        Ok(r) => Ok(Some(r)),
        Err(p) => Err(TestCaseError::fail(format!("from_toml panicked: {p}\n{text}"))),
    }
}

/// The non-finite numbers of a report, by name.
fn non_finite(r: &RunReport) -> Vec<String> {
    let mut bad = Vec::new();
    let mut check = |name: &str, v: f64| {
        if !v.is_finite() {
            bad.push(format!("{name} = {v}"));
        }
    };
    check("d_rms_m", r.d_rms_m);
    check("final_distance_m", r.final_distance_m);
    for (name, p) in [
        ("approaching", &r.phases.approaching),
        ("tracking", &r.phases.tracking),
    ] {
        if let Some(d) = p.d_rms_m {
            check(&format!("phases.{name}.d_rms_m"), d);
        }
    }
    for (i, v) in r.lyapunov_at_updates.iter().enumerate() {
        check(&format!("lyapunov_at_updates[{i}]"), *v);
    }
    for (i, v) in r.lyapunov_rate_at_updates.iter().enumerate() {
        check(&format!("lyapunov_rate_at_updates[{i}]"), *v);
    }
    bad
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Any text: `from_toml` returns (Ok or Err) without panicking, and what it accepts
    /// compiles and simulates.
    #[test]
    fn arbitrary_text_never_panics(text in arbitrary_text()) {
        if let Some(Ok(s)) = load(&text)? {
            check_accepted(&s)?;
        }
    }

    /// Mutated presets: `from_toml` never panics; an accepted scenario compiles and a short
    /// run of it simulates without panicking.
    #[test]
    fn mutated_presets_never_panic_and_accepted_ones_simulate(text in mutated_scenario()) {
        if let Some(Ok(s)) = load(&text)? {
            check_accepted(&s)?;
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// An accepted scenario's short run reports only finite numbers.
    ///
    /// Found a bug (core, scenario validation), since fixed: values were checked to be finite
    /// but not bounded, so a finite start pose, reference or gain large enough that `d²` or
    /// `V` overflows was accepted and the report carried NaN or inf (`null` in JSON); random
    /// cases found it in about 1 of 130. Minimal inputs: [`huge_start_position_is_rejected`],
    /// [`huge_gains_are_rejected`].
    #[test]
    fn accepted_scenarios_report_only_finite_numbers(text in mutated_scenario()) {
        if let Some(Ok(s)) = load(&text)? {
            if let Some(report) = check_accepted(&s)? {
                let bad = non_finite(&report);
                prop_assert!(bad.is_empty(), "{:?}\n{}", bad, text);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// An accepted scenario's plan is one the services can exchange: every segment lasts at
    /// least 1 ns and has finite velocities (what `ipc_types::convert::plan_from_wire`
    /// demands), and its path stays finite.
    ///
    /// Guards a bug (core, `shapes::eight`), since fixed: the arcs' duration and turn rate
    /// were derived from `radius` and `speed` unchecked, so an accepted eight could have arcs
    /// of 0 ns and an infinite turn rate, a plan every service refuses on the wire. Random
    /// cases reach it only now and then; the minimal inputs are in
    /// [`eight_with_a_huge_or_tiny_radius_compiles_to_an_invalid_plan`].
    #[test]
    fn accepted_scenarios_compile_to_valid_plans(text in mutated_scenario()) {
        if let Some(Ok(s)) = load(&text)? {
            let plan = s.compile().unwrap().plan;
            prop_assert!(
                plan.segments().iter().all(|g| g.duration > 0 && g.velocity.is_finite())
                    && plan.end().is_finite(),
                "{:?}\n{}",
                plan.segments(),
                text
            );
        }
    }
}

// --- Minimal inputs of the bugs these tests found (fixed in the core's validation) ---------------

/// A preset as TOML with `from` replaced by `to` (the text must occur).
fn preset_with(name: &str, from: &str, to: &str) -> String {
    let text = preset(name).unwrap().to_toml();
    assert!(text.contains(from), "{from:?} not in {name}");
    text.replacen(from, to, 1)
}

/// Was a bug (core, `Plan::new` / `shapes::eight`): `from_toml` panicked (debug builds;
/// release wrapped to a negative total duration) on an eight of radius 1e9 m: each of its 8
/// arcs lasts 3.9e18 ns and their sum overflows i64. Now an `Err`.
#[test]
fn eight_with_a_huge_radius_is_rejected_not_a_panic() {
    let text = preset_with("paper-experiment", "radius = 2.0", "radius = 1e9");
    let r = catching(|| Scenario::from_toml(&text));
    assert!(matches!(r, Ok(Err(_))), "{r:?}");
}

/// Was a bug (core, same overflow): two explicit segments of 5e9 s each, both valid
/// durations alone, sum past i64::MAX ns and `from_toml` panicked. Now an `Err`.
#[test]
fn segments_summing_past_292_years_are_rejected_not_a_panic() {
    let mut doc: Table = preset("paper-track").unwrap().to_toml().parse().unwrap();
    let reference: Table = "shape = \"segments\"\n\
         start = { x = 0.0, y = 0.0, theta = 0.0 }\n\
         segments = [{ duration_s = 5e9, v = 0.0, w = 0.0 }, { duration_s = 5e9, v = 0.0, w = 0.0 }]"
        .parse()
        .unwrap();
    doc.insert("reference".into(), reference.into());
    let text = toml::to_string(&doc).unwrap();
    let r = catching(|| Scenario::from_toml(&text));
    assert!(matches!(r, Ok(Err(_))), "{r:?}");
}

/// Was a bug (core, scenario validation): `reference.laps` had no upper bound;
/// `laps = 4294967295` asked `shapes::eight` for 3.4e10 segments (over 800 GB) inside
/// `from_toml`, which allocated until the process was killed. Tested with
/// `laps = 1_000_000` (2e6 segments, harmless even if it were accepted).
#[test]
fn eight_with_absurd_laps_is_rejected() {
    let text = preset_with("paper-experiment", "laps = 1", "laps = 1000000");
    assert!(Scenario::from_toml(&text).is_err());
}

/// Was a bug (core, scenario validation): a finite robot start 1e160 m away was accepted and
/// the report carried NaN/inf. Positions are now bounded (1e6 m) and such a start is refused
/// with the key named.
#[test]
fn huge_start_position_is_rejected() {
    let mut s = preset("paper-reach").unwrap();
    s.robot.start.x = -1e160;
    match Scenario::from_toml(&s.to_toml()) {
        Err(stc_core::ScenarioError::Invalid { key, .. }) => assert_eq!(key, "robot.start.x"),
        other => panic!("expected a refusal naming robot.start.x, got {other:?}"),
    }
}

/// Was a bug (core, scenario validation): finite but huge gains overflowed V. Gains are now
/// bounded (1e6) and refused with the key named.
#[test]
fn huge_gains_are_rejected() {
    for (lambda, k_v1, key) in [
        (1e308, 0.1, "controller.approach.lambda"),
        (0.01, 1e300, "controller.approach.k_v1"),
    ] {
        let mut s = preset("paper-reach").unwrap();
        s.controller.approach.lambda = lambda;
        s.controller.approach.k_v1 = k_v1;
        match Scenario::from_toml(&s.to_toml()) {
            Err(stc_core::ScenarioError::Invalid { key: k, .. }) => assert_eq!(k, key),
            other => panic!("expected a refusal naming {key}, got {other:?}"),
        }
    }
}

/// Was a bug (core, `shapes::eight`): `radius = 1e10` (arcs of 3.9e19 ns do not fit
/// `from_seconds`, which falls back to 0) and `radius = 1e-12` (arcs of 0.004 ns round to 0)
/// compiled to arcs of 0 ns; `radius = 1e-310` (subnormal, > 0) also gave
/// `w = speed / radius = inf`. Each was accepted by `from_toml`; now refused, or (if
/// accepted) a valid plan.
#[test]
fn eight_with_a_huge_or_tiny_radius_compiles_to_an_invalid_plan() {
    for radius in ["1e10", "1e-12", "1e-310"] {
        let text = preset_with("paper-experiment", "radius = 2.0", &format!("radius = {radius}"));
        if let Ok(s) = Scenario::from_toml(&text) {
            let plan = s.compile().unwrap().plan;
            assert!(
                plan.segments()
                    .iter()
                    .all(|g| g.duration > 0 && g.velocity.is_finite()),
                "radius {radius}: {:?}",
                &plan.segments()[..1]
            );
        }
    }
}

/// Was a bug (core, `[plant]` validation): `plant.disturbance.v_max = f64::MAX` was accepted
/// (only `>= 0` was checked) and the realistic plant panicked drawing from
/// `[-MAX, MAX]`, whose width overflows. Every rate of `[plant]` is now bounded (1e3) and
/// refused with its key named.
#[test]
fn huge_disturbance_is_rejected() {
    let text = preset_with(
        "paper-experiment",
        "[trigger]",
        "[plant.disturbance]\nperiod_s = 0.5\nv_max = 1.7976931348623157e308\nw_max = 0.02\n\n[trigger]",
    );
    match Scenario::from_toml(&text) {
        Err(stc_core::ScenarioError::Invalid { key, .. }) => assert_eq!(key, "plant.disturbance.v_max"),
        other => panic!("expected a refusal naming plant.disturbance.v_max, got {other:?}"),
    }
}
