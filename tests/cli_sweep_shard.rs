//! `peghole sweep --shard K/N --out FILE` and `peghole sweep merge`: four shards run as four
//! processes merge into exactly the unsharded sweep's summary (every number, as JSON text, and
//! the table); a merge refuses files of another sweep, missing and duplicated runs and a file
//! cut off mid-line, naming the file, the line or the indices; `--shard auto` reads a Slurm job
//! array and a Kubernetes Indexed Job and names the variable that is missing or wrong.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

/// Small enough for a loaded 2-core machine (a few seconds a process), large enough that every
/// shard holds several runs and the bands and quantiles mix runs of every shard.
const N: &str = "12";

/// Every variable `--shard auto` reads: removed from each child so the host's own (a CI job
/// that runs under Slurm, say) cannot leak in.
const SHARD_VARS: [&str; 7] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP",
    "JOB_COMPLETION_INDEX",
    "PEGHOLE_SHARD_COUNT",
];

fn peghole() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_peghole"));
    for var in SHARD_VARS {
        c.env_remove(var);
    }
    c.stdin(Stdio::null());
    c
}

fn run(c: &mut Command) -> Output {
    c.output().expect("peghole runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The unsharded sweep (JSON and table) and four shard files, made once for all the tests.
struct Fixture {
    dir: tempfile::TempDir,
    full_json: serde_json::Value,
    full_table: String,
    shards: Vec<PathBuf>,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let shards: Vec<PathBuf> = (1..=4)
            .map(|k| dir.path().join(format!("shard-{k}.jsonl")))
            .collect();
        // The four shards as four separate processes, at the same time.
        let children: Vec<_> = shards
            .iter()
            .enumerate()
            .map(|(i, path)| {
                peghole()
                    .args(["sweep", "--sim", "--n", N, "--shard"])
                    .arg(format!("{}/4", i + 1))
                    .arg("--out")
                    .arg(path)
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped())
                    .spawn()
                    .expect("shard starts")
            })
            .collect();
        // The unsharded sweep writes its runs too (`--out` without `--shard`: one shard of one).
        let full = run(peghole()
            .args(["sweep", "--sim", "--n", N, "--json", "--out"])
            .arg(dir.path().join("whole.jsonl")));
        assert!(full.status.success(), "{}", stderr(&full));
        let full_table = run(peghole().args(["sweep", "--sim", "--n", N]));
        assert!(full_table.status.success(), "{}", stderr(&full_table));
        for child in children {
            let out = child.wait_with_output().expect("shard ends");
            assert!(out.status.success(), "shard failed: {}", stderr(&out));
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(text.contains(" runs written to "), "{text}");
        }
        Fixture {
            full_json: serde_json::from_slice(&full.stdout).expect("sweep JSON"),
            full_table: String::from_utf8(full_table.stdout).expect("UTF-8"),
            dir,
            shards,
        }
    })
}

fn merge(files: &[&Path], json: bool) -> Output {
    let mut c = peghole();
    c.args(["sweep", "merge"]).args(files);
    if json {
        c.arg("--json");
    }
    run(&mut c)
}

fn shard_paths(f: &Fixture) -> Vec<&Path> {
    f.shards.iter().map(PathBuf::as_path).collect()
}

/// The JSON of `v` without the fields that are timings (or say where the sweep ran).
fn without_timing(v: &serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    let mut map = v.as_object().expect("object").clone();
    for key in ["wall_time_s", "threads", "merged_files"] {
        assert!(map.remove(key).is_some(), "no {key} in the output");
    }
    let runs = map
        .get_mut("runs")
        .and_then(|r| r.as_array_mut())
        .expect("runs");
    for r in runs {
        r.as_object_mut()
            .expect("run")
            .remove("wall_time_s")
            .expect("run wall time");
    }
    map
}

#[test]
fn four_shard_processes_merge_into_the_unsharded_sweep_bit_for_bit() {
    let f = fixture();
    // Shards in a shuffled order: the merge sorts by run index.
    let mut files = shard_paths(f);
    files.reverse();
    let merged = merge(&files, true);
    assert!(merged.status.success(), "{}", stderr(&merged));
    let merged: serde_json::Value = serde_json::from_slice(&merged.stdout).expect("merge JSON");
    assert_eq!(merged["merged_files"], 4);
    assert!(merged["wall_time_s"].is_null());

    let full = without_timing(&f.full_json);
    let merged = without_timing(&merged);
    assert_eq!(
        full.keys().collect::<Vec<_>>(),
        merged.keys().collect::<Vec<_>>()
    );
    // Compared as JSON text, field by field: equal text is equal bits (shortest round-trip
    // formatting), and the message shows the field that differs.
    for (key, value) in &full {
        assert_eq!(
            serde_json::to_string(value).expect("json"),
            serde_json::to_string(&merged[key]).expect("json"),
            "{key} differs between the sweep and the merge of its shards"
        );
    }
    assert_eq!(full["n"], 12);
    assert_eq!(full["runs"].as_array().map(Vec::len), Some(12));

    // The unsharded sweep's own file merges to the same numbers.
    let whole = f.dir.path().join("whole.jsonl");
    let alone = merge(&[whole.as_path()], true);
    assert!(alone.status.success(), "{}", stderr(&alone));
    let alone: serde_json::Value = serde_json::from_slice(&alone.stdout).expect("merge JSON");
    assert_eq!(
        serde_json::to_string(&without_timing(&alone)).expect("json"),
        serde_json::to_string(&full).expect("json")
    );

    // The table too: every line after the first (which names threads and wall time).
    let table = merge(&files, false);
    assert!(table.status.success(), "{}", stderr(&table));
    let table = String::from_utf8(table.stdout).expect("UTF-8");
    assert!(
        table.starts_with("peghole sweep merge: 12 runs, seed 0, from 4 files"),
        "{table}"
    );
    let tail = |t: &str| t.lines().skip(1).map(str::to_owned).collect::<Vec<_>>();
    assert_eq!(tail(&f.full_table), tail(&table));
}

#[test]
fn shard_files_hold_a_header_and_their_own_indices() {
    let f = fixture();
    for (k, path) in f.shards.iter().enumerate() {
        let text = std::fs::read_to_string(path).expect("read");
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).expect("every line is JSON"))
            .collect();
        let header = &lines[0]["header"];
        assert_eq!(header["shard"]["number"], k + 1);
        assert_eq!(header["shard"]["count"], 4);
        assert_eq!(header["sweep"]["n"], 12);
        let mut indices: Vec<u64> = lines[1..]
            .iter()
            .map(|l| l["run"]["index"].as_u64().expect("index"))
            .collect();
        indices.sort_unstable();
        let k = k as u64;
        assert_eq!(indices, vec![k, k + 4, k + 8], "{}", path.display());
    }
}

/// How a test changes a header's sweep identity.
type Edit = fn(&mut serde_json::Value);

/// An environment for `--shard auto` and what its error must say.
type EnvCase = (Vec<(&'static str, String)>, &'static [&'static str]);

/// A copy of shard `k` (1-based) with its header changed by `edit`.
fn edited_shard(
    f: &Fixture,
    k: usize,
    name: &str,
    edit: impl Fn(&mut serde_json::Value),
) -> PathBuf {
    let text = std::fs::read_to_string(&f.shards[k - 1]).expect("read");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut header: serde_json::Value = serde_json::from_str(&lines[0]).expect("header");
    edit(&mut header["header"]["sweep"]);
    lines[0] = serde_json::to_string(&header).expect("json");
    let path = f.dir.path().join(name);
    std::fs::write(&path, lines.join("\n") + "\n").expect("write");
    path
}

#[test]
fn merge_refuses_shards_of_another_sweep_and_names_what_differs() {
    let f = fixture();
    let cases: [(&str, Edit, &str); 4] = [
        ("other-n.jsonl", |s| s["n"] = 13.into(), "--n 12 vs 13"),
        (
            "other-seed.jsonl",
            |s| s["seed"] = 7.into(),
            "--seed 0 vs 7",
        ),
        (
            "other-scenario.jsonl",
            |s| {
                let toml = s["scenario_toml"]
                    .as_str()
                    .expect("toml")
                    .replace("friction = 0.3", "friction = 0.4");
                s["scenario_toml"] = toml.into();
            },
            "base scenario",
        ),
        (
            "other-build.jsonl",
            |s| s["executable"] = "crc32 00000000, 1 bytes".into(),
            "executable",
        ),
    ];
    for (name, edit, expected) in cases {
        let other = edited_shard(f, 2, name, edit);
        let files = [
            f.shards[0].as_path(),
            other.as_path(),
            f.shards[2].as_path(),
            f.shards[3].as_path(),
        ];
        let out = merge(&files, false);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains("different sweep"), "{name}: {err}");
        assert!(err.contains(expected), "{name}: {err}");
        assert!(err.contains(name), "the message names the file: {err}");
        assert!(out.stdout.is_empty(), "no summary on a refused merge");
    }
    // A header that names an empty sweep is refused, not summarised (there is nothing to sum).
    let empty = edited_shard(f, 1, "no-runs.jsonl", |s| s["n"] = 0.into());
    let out = merge(&[empty.as_path()], false);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no-runs.jsonl:1"), "{err}");
    assert!(err.contains("--n 0"), "{err}");
}

#[test]
fn merge_names_missing_and_duplicated_runs() {
    let f = fixture();
    let p = shard_paths(f);
    let missing = merge(&[p[0], p[1], p[3]], false);
    let err = stderr(&missing);
    assert_eq!(missing.status.code(), Some(1), "{err}");
    // Shard 3/4 holds runs 2, 6 and 10.
    assert!(err.contains("missing"), "{err}");
    assert!(err.contains("2, 6, 10 (3 of 12)"), "{err}");

    let twice = merge(&[p[0], p[1], p[2], p[3], p[1]], false);
    let err = stderr(&twice);
    assert_eq!(twice.status.code(), Some(1), "{err}");
    assert!(err.contains("more than once"), "{err}");
    for index in ["1 (", "5 (", "9 ("] {
        assert!(err.contains(index), "{index}: {err}");
    }
    assert!(err.contains("shard-2.jsonl:"), "{err}");
}

#[test]
fn merge_of_a_file_cut_mid_line_names_the_file_and_line() {
    let f = fixture();
    let text = std::fs::read(&f.shards[1]).expect("read");
    // Cut in the middle of the third line (the second run), as a killed job leaves it.
    let newlines: Vec<usize> = text
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .map(|(i, _)| i)
        .collect();
    let cut_at = newlines[1] + 1 + (newlines[2] - newlines[1]) / 2;
    let cut = f.dir.path().join("killed.jsonl");
    std::fs::write(&cut, &text[..cut_at]).expect("write");
    let p = shard_paths(f);
    let out = merge(&[p[0], cut.as_path(), p[2], p[3]], false);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("killed.jsonl:3"), "{err}");
    assert!(err.contains("middle of a line"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    // A line that is not a sweep line: named by file and line too.
    let garbage = f.dir.path().join("garbage.jsonl");
    let mut text = std::fs::read_to_string(&f.shards[1]).expect("read");
    text.push_str("{\"run\": 5}\n");
    std::fs::write(&garbage, text).expect("write");
    let out = merge(&[p[0], garbage.as_path(), p[2], p[3]], false);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("garbage.jsonl:5"), "{err}");
}

#[test]
fn bad_shard_flags_are_refused_before_any_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out_file = dir.path().join("x.jsonl");
    for (shard, expected) in [
        ("0/4", "K counts from 1"),
        ("5/4", "K counts from 1"),
        ("1/0", "N must be at least 1"),
        ("two/4", "expected K/N"),
        ("1/4/2", "expected K/N"),
    ] {
        let out = run(peghole()
            .args(["sweep", "--sim", "--n", "4", "--shard", shard, "--out"])
            .arg(&out_file));
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{shard}: {err}");
        assert!(err.contains(expected), "{shard}: {err}");
    }
    // --shard writes its runs to a file: without --out it is a usage error.
    let out = run(peghole().args(["sweep", "--sim", "--n", "4", "--shard", "1/2"]));
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("--out"), "{}", stderr(&out));
    assert!(!out_file.exists(), "nothing was written");
}

fn auto(env: &[(&str, &str)], out_file: &Path) -> Output {
    let mut c = peghole();
    c.args(["sweep", "--sim", "--n", "2", "--shard", "auto", "--out"])
        .arg(out_file);
    for (k, v) in env {
        c.env(k, v);
    }
    run(&mut c)
}

#[test]
fn shard_auto_without_or_with_a_broken_environment_names_the_variable() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out_file = dir.path().join("x.jsonl");
    let slurm = |id: &str, count: &str, min: &str, max: &str, step: &str| {
        vec![
            ("SLURM_ARRAY_TASK_ID", id.to_owned()),
            ("SLURM_ARRAY_TASK_COUNT", count.to_owned()),
            ("SLURM_ARRAY_TASK_MIN", min.to_owned()),
            ("SLURM_ARRAY_TASK_MAX", max.to_owned()),
            ("SLURM_ARRAY_TASK_STEP", step.to_owned()),
        ]
    };
    let cases: Vec<EnvCase> = vec![
        (vec![], &["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]),
        (
            vec![("JOB_COMPLETION_INDEX", "1".to_owned())],
            &["PEGHOLE_SHARD_COUNT"],
        ),
        (
            vec![
                ("JOB_COMPLETION_INDEX", "4".to_owned()),
                ("PEGHOLE_SHARD_COUNT", "4".to_owned()),
            ],
            &["JOB_COMPLETION_INDEX=4", "PEGHOLE_SHARD_COUNT=4"],
        ),
        (
            vec![
                ("JOB_COMPLETION_INDEX", "one".to_owned()),
                ("PEGHOLE_SHARD_COUNT", "4".to_owned()),
            ],
            &["JOB_COMPLETION_INDEX=\"one\"", "not a whole number"],
        ),
        (
            slurm("abc", "4", "0", "3", "1"),
            &["SLURM_ARRAY_TASK_ID=\"abc\""],
        ),
        (slurm("7", "4", "0", "3", "1"), &["SLURM_ARRAY_TASK_ID=7"]),
        // `--array=1,3,7`: 3 tasks, but 1..=7 at step 1 would be 7.
        (
            slurm("3", "3", "1", "7", "1"),
            &["SLURM_ARRAY_TASK_COUNT=3", "evenly stepped"],
        ),
        (
            vec![("SLURM_ARRAY_TASK_ID", "0".to_owned())],
            &["SLURM_ARRAY_TASK_MIN is not set"],
        ),
        (
            vec![
                ("SLURM_ARRAY_TASK_ID", "0".to_owned()),
                ("JOB_COMPLETION_INDEX", "0".to_owned()),
            ],
            &["both"],
        ),
    ];
    for (env, expected) in cases {
        let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
        let out = auto(&env, &out_file);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{env:?}: {err}");
        for e in expected {
            assert!(err.contains(e), "{env:?}: expected {e:?} in: {err}");
        }
    }
    assert!(!out_file.exists(), "nothing was written");
}

fn header_shard(path: &Path) -> (u64, u64) {
    let text = std::fs::read_to_string(path).expect("read");
    let first: serde_json::Value =
        serde_json::from_str(text.lines().next().expect("a header")).expect("JSON");
    let s = &first["header"]["shard"];
    (
        s["number"].as_u64().expect("number"),
        s["count"].as_u64().expect("count"),
    )
}

#[test]
fn shard_auto_reads_a_stepped_slurm_array_and_a_kubernetes_indexed_job() {
    let dir = tempfile::tempdir().expect("tempdir");
    // `sbatch --array=1-3:2`: tasks 1 and 3; task 3 is the second of two shards.
    let slurm_file = dir.path().join("slurm.jsonl");
    let out = auto(
        &[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ],
        &slurm_file,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("shard 2/2 (Slurm array task 3"));
    assert_eq!(header_shard(&slurm_file), (2, 2));

    // Completion index 0 of a 2-completion Indexed Job: the first of two shards.
    let k8s_file = dir.path().join("k8s.jsonl");
    let out = auto(
        &[("JOB_COMPLETION_INDEX", "0"), ("PEGHOLE_SHARD_COUNT", "2")],
        &k8s_file,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(header_shard(&k8s_file), (1, 2));

    // Together the two are the whole two-run sweep.
    let merged = merge(&[&k8s_file, &slurm_file], true);
    assert!(merged.status.success(), "{}", stderr(&merged));
    let j: serde_json::Value = serde_json::from_slice(&merged.stdout).expect("JSON");
    assert_eq!(j["n"], 2);
    assert_eq!(j["runs"][0]["index"], 0);
    assert_eq!(j["runs"][1]["index"], 1);
}
