//! Property tests of the sans-I/O codecs: encode → decode is the identity, and arbitrary
//! bytes never panic a decoder.

use peghole_ur_io::netft::{FtStatus, RdtCommand, RdtRecord, RdtRequest};
use peghole_ur_io::rtde::{DataType, ProtocolVersion, Recipe, Reply, Request, Value};
use proptest::prelude::*;

fn name() -> impl Strategy<Value = String> {
    "[a-z_][a-z0-9_]{0,30}"
}

fn data_type() -> impl Strategy<Value = DataType> {
    prop_oneof![
        Just(DataType::Bool),
        Just(DataType::Uint8),
        Just(DataType::Uint32),
        Just(DataType::Uint64),
        Just(DataType::Int32),
        Just(DataType::Double),
        Just(DataType::Vector3d),
        Just(DataType::Vector6d),
        Just(DataType::Vector6Int32),
        Just(DataType::Vector6Uint32),
    ]
}

fn value_of(t: DataType) -> BoxedStrategy<Value> {
    // Finite doubles only: NaN != NaN would fail equality, not the codec.
    let f = -1e9f64..1e9;
    match t {
        DataType::Bool => any::<bool>().prop_map(Value::Bool).boxed(),
        DataType::Uint8 => any::<u8>().prop_map(Value::Uint8).boxed(),
        DataType::Uint32 => any::<u32>().prop_map(Value::Uint32).boxed(),
        DataType::Uint64 => any::<u64>().prop_map(Value::Uint64).boxed(),
        DataType::Int32 => any::<i32>().prop_map(Value::Int32).boxed(),
        DataType::Double => f.prop_map(Value::Double).boxed(),
        DataType::Vector3d => prop::array::uniform3(f).prop_map(Value::Vector3d).boxed(),
        DataType::Vector6d => prop::array::uniform6(f).prop_map(Value::Vector6d).boxed(),
        DataType::Vector6Int32 => prop::array::uniform6(any::<i32>())
            .prop_map(Value::Vector6Int32)
            .boxed(),
        DataType::Vector6Uint32 => prop::array::uniform6(any::<u32>())
            .prop_map(Value::Vector6Uint32)
            .boxed(),
    }
}

fn recipe_and_values() -> impl Strategy<Value = (Recipe, Vec<Value>)> {
    (
        1u8..=255,
        prop::collection::vec((name(), data_type()), 1..20),
    )
        .prop_flat_map(|(id, fields)| {
            let values: Vec<BoxedStrategy<Value>> =
                fields.iter().map(|(_, t)| value_of(*t)).collect();
            (Just(Recipe { id, fields }), values)
        })
}

proptest! {
    #[test]
    fn data_packages_round_trip((recipe, values) in recipe_and_values()) {
        let data = recipe.encode(&values).expect("values match their recipe");
        prop_assert_eq!(data.payload.len(), recipe.payload_len());
        let mut bytes = Vec::new();
        Reply::Data(data.clone()).encode(&mut bytes);
        let Reply::Data(back) = Reply::decode(&bytes, ProtocolVersion::V2).expect("decodes") else {
            panic!("not a data package")
        };
        prop_assert_eq!(&back, &data);
        prop_assert_eq!(recipe.decode(&back.payload).expect("payload fits"), values);
    }

    #[test]
    fn setup_requests_round_trip(names in prop::collection::vec(name(), 1..40), f in 1.0f64..500.0) {
        for (req, v) in [
            (Request::SetupOutputs { frequency_hz: Some(f), variables: names.clone() }, ProtocolVersion::V2),
            (Request::SetupOutputs { frequency_hz: None, variables: names.clone() }, ProtocolVersion::V1),
            (Request::SetupInputs { variables: names.clone() }, ProtocolVersion::V2),
        ] {
            let mut bytes = Vec::new();
            req.encode(&mut bytes);
            prop_assert_eq!(Request::decode(&bytes, v).expect("decodes"), req);
        }
    }

    #[test]
    fn rdt_round_trip(rdt in any::<u32>(), ft in any::<u32>(), status in any::<u32>(), counts in prop::array::uniform6(any::<i32>()), count in any::<u32>()) {
        let rec = RdtRecord { rdt_sequence: rdt, ft_sequence: ft, status: FtStatus(status), counts };
        let mut bytes = Vec::new();
        rec.encode(&mut bytes);
        prop_assert_eq!(RdtRecord::decode(&bytes), Ok(rec));
        let req = RdtRequest { command: RdtCommand::StartRealtime, sample_count: count };
        let mut bytes = Vec::new();
        req.encode(&mut bytes);
        prop_assert_eq!(RdtRequest::decode(&bytes), Ok(req));
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        for v in [ProtocolVersion::V1, ProtocolVersion::V2] {
            let _ = Request::decode(&bytes, v);
            let _ = Reply::decode(&bytes, v);
        }
        let _ = RdtRecord::decode_datagram(&bytes);
        let _ = RdtRequest::decode(&bytes);
        let _ = peghole_ur_io::script::classify(&String::from_utf8_lossy(&bytes));
        let recipe = Recipe { id: 1, fields: vec![("x".into(), DataType::Vector6d)] };
        let _ = recipe.decode(&bytes);
    }

    #[test]
    fn framed_garbage_with_valid_header_never_panics(kind in any::<u8>(), body in prop::collection::vec(any::<u8>(), 0..100)) {
        let mut bytes = ((body.len() + 3) as u16).to_be_bytes().to_vec();
        bytes.push(kind);
        bytes.extend_from_slice(&body);
        for v in [ProtocolVersion::V1, ProtocolVersion::V2] {
            let _ = Request::decode(&bytes, v);
            let _ = Reply::decode(&bytes, v);
        }
    }
}
