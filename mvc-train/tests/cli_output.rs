//! What the `mvc` binary prints when its output is read by a program: `--json` on `mvc infer`
//! and `mvc eval` is one JSON document on stdout and nothing else, and a long command whose
//! stdout is a pipe prints progress lines (count, percent, elapsed, ETA).

use std::path::Path;
use std::process::Command;

fn mvc(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_mvc"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "mvc {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn json_output_and_progress_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    // stdout is a pipe here: progress lines, every 5% at most, ending at 100%.
    let text = mvc(&[
        "data",
        "synth",
        "--category",
        "car",
        "--instances",
        "10",
        "--views",
        "2",
        "--seed",
        "1",
        "--out",
        s(&data),
    ]);
    let progress: Vec<&str> = text.lines().filter(|l| l.starts_with("synth: ")).collect();
    assert!(
        progress
            .last()
            .is_some_and(|l| l.starts_with("synth: 10/10 (100%)") && l.contains("ETA")),
        "{text}"
    );
    assert!(progress.len() <= 21, "{text}");

    let model = tmp.path().join("m.mvc");
    mvc(&[
        "export",
        "--random-init",
        "3",
        "--size",
        "small",
        "--format",
        "int8",
        "--out",
        s(&model),
    ]);
    let image = data.join("car_00000").join("rgb_0.png");
    let out = tmp.path().join("infer");
    let text = mvc(&[
        "infer",
        "--model",
        s(&model),
        "--image",
        s(&image),
        "--out",
        s(&out),
        "--json",
    ]);
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("pose.json")).unwrap()).unwrap();
    assert_eq!(json, file);
    assert_eq!(json["hypotheses"].as_array().unwrap().len(), 4);

    let text = mvc(&["eval", "--model", s(&model), "--data", s(&data), "--json"]);
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(json["iou"].as_f64().is_some(), "{json}");
    assert!(json["images"].as_u64().unwrap() > 0, "{json}");
    let baseline = json["baseline"]["iou"].as_f64();
    assert!(
        baseline.is_some_and(|v| v > 0.0 && v <= 1.0),
        "every evaluation reports the mean-shape baseline: {json}"
    );
}
