//! The metrics equal scikit-learn's on the same predictions (fixture from scripts/make_metrics_fixture.py).

use diverlink::Gesture;
use diverlink::eval::metrics::{self, Confusion};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    y_true: Vec<String>,
    y_pred: Vec<String>,
    accuracy: f64,
    macro_f1: f64,
    weighted_f1: f64,
    labels: Vec<String>,
    precision: Vec<f64>,
    recall: Vec<f64>,
    f1: Vec<f64>,
    support: Vec<u64>,
    confusion: Vec<Vec<u64>>,
}

fn parse(names: &[String]) -> Vec<Gesture> {
    names.iter().map(|n| n.parse().expect("fixture label")).collect()
}

fn close(a: f64, b: f64, what: &str) {
    assert!((a - b).abs() < 1e-12, "{what}: ours {a}, scikit-learn {b}");
}

#[test]
fn metrics_match_scikit_learn() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/metrics/sklearn_cases.json"
    ))
    .expect("fixture");
    let fixture: Fixture = serde_json::from_str(&text).expect("fixture JSON");
    assert!(fixture.cases.len() >= 5);
    for case in &fixture.cases {
        let t = parse(&case.y_true);
        let p = parse(&case.y_pred);
        let name = &case.name;
        close(
            metrics::accuracy(&t, &p),
            case.accuracy,
            &format!("{name} accuracy"),
        );
        close(
            metrics::macro_f1(&t, &p),
            case.macro_f1,
            &format!("{name} macro F1"),
        );
        close(
            metrics::weighted_f1(&t, &p),
            case.weighted_f1,
            &format!("{name} weighted F1"),
        );
        let per_class = metrics::per_class(&t, &p);
        let labels: Vec<Gesture> = per_class.iter().map(|(g, _)| *g).collect();
        assert_eq!(labels, parse(&case.labels), "{name} labels");
        for (i, (g, s)) in per_class.iter().enumerate() {
            close(s.precision, case.precision[i], &format!("{name} {g} precision"));
            close(s.recall, case.recall[i], &format!("{name} {g} recall"));
            close(s.f1, case.f1[i], &format!("{name} {g} F1"));
            assert_eq!(s.support, case.support[i], "{name} {g} support");
        }
        let c = Confusion::from_pairs(t.iter().copied().zip(p.iter().copied()));
        assert_eq!(c.rows(), case.confusion.as_slice(), "{name} confusion matrix");
    }
}
