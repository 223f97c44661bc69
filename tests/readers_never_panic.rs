//! Never-panic properties of the two text readers of the binary (issue #15, item 1): the
//! scenario TOML reader (`peghole_scenario::Scenario::from_toml_str`, behind `--scenario` and
//! `--cell`) and the calibration samples CSV reader (`peghole_ft_calib::read_samples_csv`,
//! behind `calibrate --samples`, which adds the file's name to its errors). Each property runs 2000 seeded
//! random inputs: mutations of a valid file (numbers swapped for extreme or non-numbers, lines
//! dropped, duplicated or cut, bytes inserted) and raw byte strings. A panic fails the test
//! naming the case and the input; every error must name what it is about.
//!
//! `fuzz/` has the coverage-guided versions of both (`scenario`, `samples_csv`).

use std::panic::{AssertUnwindSafe, catch_unwind};

use peghole_scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CASES: usize = 2000;

/// Values a mutation puts where a number was.
const NASTY: [&str; 16] = [
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-320",
    "99999999999999999999",
    "\"x\"",
    "[]",
    "true",
    "0x10",
    "1_0",
    "",
];

/// Replaces runs of digits in `text` with nasty values, drops, duplicates or cuts lines, and
/// inserts random bytes, a few times each.
fn mutate(text: &str, rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for _ in 0..rng.random_range(1..6) {
        if lines.is_empty() {
            break;
        }
        let i = rng.random_range(0..lines.len());
        match rng.random_range(0..5) {
            0 => {
                lines.remove(i);
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => {
                let cut = rng.random_range(0..=lines[i].len());
                let cut = (0..=cut)
                    .rev()
                    .find(|c| lines[i].is_char_boundary(*c))
                    .unwrap_or(0);
                lines[i].truncate(cut);
            }
            _ => {
                // A number on the line becomes a nasty value.
                let line = &lines[i];
                if let Some(start) = line.find(|c: char| c.is_ascii_digit()) {
                    let end = line[start..]
                        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e'))
                        .map_or(line.len(), |e| start + e);
                    let nasty = NASTY[rng.random_range(0..NASTY.len())];
                    lines[i] = format!("{}{nasty}{}", &line[..start], &line[end..]);
                }
            }
        }
    }
    let mut bytes = lines.join("\n").into_bytes();
    if rng.random_bool(0.3) {
        let at = rng.random_range(0..=bytes.len());
        let junk: Vec<u8> = (0..rng.random_range(1..8)).map(|_| rng.random()).collect();
        bytes.splice(at..at, junk);
    }
    bytes
}

fn random_bytes(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let alphabet = b"[]=.,\"'#\n\r\t -+0123456789eEnaifxyz_abcdefghijklmnopqrstuvwtr";
    (0..rng.random_range(0..200))
        .map(|_| {
            if rng.random_bool(0.9) {
                alphabet[rng.random_range(0..alphabet.len())]
            } else {
                rng.random()
            }
        })
        .collect()
}

/// Runs `check` on each input, turning a panic into a failure that shows the input.
fn for_each_case(seed: u64, valid: &str, check: impl Fn(&[u8])) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for case in 0..CASES {
        let input = if case % 4 == 3 {
            random_bytes(&mut rng)
        } else {
            mutate(valid, &mut rng)
        };
        if catch_unwind(AssertUnwindSafe(|| check(&input))).is_err() {
            panic!(
                "case {case} (seed {seed}) panicked on {:?}",
                String::from_utf8_lossy(&input)
            );
        }
    }
}

#[test]
fn the_scenario_reader_never_panics_and_what_it_accepts_is_valid() {
    let valid = Scenario::default().to_toml().expect("prints");
    for_each_case(15, &valid, |input| {
        let text = String::from_utf8_lossy(input);
        match Scenario::from_toml_str(&text) {
            Ok(s) => {
                s.validate().expect("an accepted scenario is valid");
                s.controller
                    .check_ranges()
                    .expect("an accepted scenario is in range");
                let printed = s.to_toml().expect("an accepted scenario prints");
                Scenario::from_toml_str(&printed).expect("and reads back");
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    });
}

#[test]
fn the_samples_csv_reader_never_panics_and_errors_say_where() {
    let mut valid = String::from("tcp_x,tcp_y,tcp_z,tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n");
    for i in 0..12 {
        let a = f64::from(i) * 0.4;
        valid.push_str(&format!(
            "0.4,0.0,0.3,{:.6},{:.6},0.0,{:.6},-0.2,{:.6},0.01,-0.02,0.0\n",
            3.0 + 0.1 * a.sin(),
            0.2 * a.cos(),
            0.5 + 14.0 * a.sin(),
            -14.0 * a.cos()
        ));
    }
    for_each_case(16, &valid, |input| {
        match peghole_ft_calib::read_samples_csv(input) {
            Ok(samples) => {
                // Every non-blank line after the header is one sample.
                let rows = input
                    .split(|&b| b == b'\n')
                    .skip(1)
                    .filter(|l| !l.trim_ascii().is_empty())
                    .count();
                assert_eq!(samples.len(), rows);
            }
            Err(e) => {
                // A line, or the header's columns: where in the file to look.
                let msg = e.to_string();
                assert!(msg.contains("line ") || msg.contains("header"), "{msg}");
            }
        }
    });
}
