//! Properties of the wrist-sensor decoders: the Robotiq tuple decoder and stream framer never
//! panic on arbitrary or mutated input, every value they accept is finite and within the
//! plausibility limits, a framed stream round-trips through `encode_tuple` whatever the
//! chunking, and the e-Series `ft_raw_wrench` backend never yields a non-finite reading.

use std::time::Instant;

use peghole_ur_io::robotiq::{
    MAX_ABS_FORCE_N, MAX_ABS_TORQUE_NM, MAX_TUPLE_LEN, TupleFramer, decode_tuple, encode_tuple,
};
use peghole_ur_io::sensor::{RtdeFtSensor, WristSensor};
use proptest::prelude::*;

fn plausible(w: &[f64; 6]) -> bool {
    w.iter().enumerate().all(|(k, v)| {
        v.is_finite()
            && v.abs()
                <= if k < 3 {
                    MAX_ABS_FORCE_N
                } else {
                    MAX_ABS_TORQUE_NM
                }
    })
}

fn wrench() -> impl Strategy<Value = [f64; 6]> {
    (
        prop::array::uniform3(-300.0..300.0f64),
        prop::array::uniform3(-30.0..30.0f64),
    )
        .prop_map(|(f, t)| [f[0], f[1], f[2], t[0], t[1], t[2]])
}

proptest! {
    #[test]
    fn tuple_decoder_never_panics_and_accepts_only_plausible_values(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        if let Ok(w) = decode_tuple(&bytes) {
            prop_assert!(plausible(&w), "{w:?}");
        }
    }

    #[test]
    fn framer_never_panics_holds_bounded_memory_and_yields_plausible_values(
        chunks in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..200), 0..20),
    ) {
        let mut f = TupleFramer::new();
        for chunk in &chunks {
            f.push(chunk);
            while let Some(r) = f.next_tuple() {
                if let Ok(w) = r {
                    prop_assert!(plausible(&w), "{w:?}");
                }
            }
            // Drained: what stays is at most one tuple in progress.
            prop_assert!(f.buffered() < MAX_TUPLE_LEN, "{}", f.buffered());
        }
    }

    #[test]
    fn encoded_stream_round_trips_at_its_resolution_whatever_the_chunking(
        wrenches in prop::collection::vec(wrench(), 1..10),
        cuts in prop::collection::vec(any::<usize>(), 0..10),
    ) {
        let mut bytes = Vec::new();
        for w in &wrenches {
            encode_tuple(w, &mut bytes);
        }
        let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
        cuts.push(bytes.len());
        cuts.sort_unstable();
        let mut f = TupleFramer::new();
        let mut got = Vec::new();
        let mut from = 0;
        for to in cuts {
            f.push(&bytes[from..to]);
            from = to;
            while let Some(r) = f.next_tuple() {
                got.push(r.expect("an encoded tuple decodes"));
            }
        }
        prop_assert_eq!(got.len(), wrenches.len());
        for (g, w) in got.iter().zip(&wrenches) {
            // Two decimals for forces, three for torques: half a unit of the last digit.
            for k in 0..6 {
                let tol = if k < 3 { 0.005 } else { 0.0005 } + 1e-9;
                prop_assert!((g[k] - w[k]).abs() <= tol, "{k}: {} vs {}", g[k], w[k]);
            }
        }
    }

    #[test]
    fn mutated_tuples_never_panic(w in wrench(), flips in prop::collection::vec((any::<usize>(), 1u8..), 1..6)) {
        let mut bytes = Vec::new();
        encode_tuple(&w, &mut bytes);
        let n = bytes.len();
        for (i, x) in &flips {
            bytes[i % n] ^= x;
        }
        if let Ok(v) = decode_tuple(&bytes) {
            prop_assert!(plausible(&v));
        }
    }

    #[test]
    fn rtde_sensor_never_yields_a_non_finite_reading(values in prop::collection::vec(prop::array::uniform6(any::<f64>()), 1..20)) {
        let mut s = RtdeFtSensor::new("ctl", 500.0);
        let t = Instant::now();
        for v in &values {
            s.push(*v, t);
            if let Ok(r) = s.latest() {
                prop_assert!(r.wrench_in_sensor.iter().all(|x| x.is_finite()));
            }
        }
    }
}
