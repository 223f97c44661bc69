//! Recipes: the negotiated layout of a data package.
//!
//! A setup request (`O` or `I`) names variables; the controller answers with one type per
//! name, or `NOT_FOUND`/`IN_USE`, and a recipe id (0 = rejected). [`Recipe::from_reply`] turns
//! that answer into a [`Recipe`] or a [`RecipeError`] that names the variable, and the recipe
//! then packs and unpacks the nameless, recipe-ordered values of `U` packages.

use super::messages::DataPackage;
use super::types::{DataType, FieldType, Value};
use crate::bytes::exact_len;
use crate::error::DecodeError;

/// Why a setup reply does not give a usable recipe.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RecipeError {
    /// The controller has no variable of this name (`NOT_FOUND`).
    #[error("RTDE variable {variable:?} not found on the controller")]
    NotFound {
        /// The variable.
        variable: String,
    },
    /// Another live RTDE connection already controls this input (`IN_USE`).
    #[error("RTDE input {variable:?} is in use by another connection")]
    InUse {
        /// The variable.
        variable: String,
    },
    /// The reply lists a different number of types than variables were requested.
    #[error("RTDE setup reply has {got} types for {expected} requested variables")]
    CountMismatch {
        /// Variables requested.
        expected: usize,
        /// Types returned.
        got: usize,
    },
    /// The controller rejected the recipe (id 0) without naming a field.
    #[error("RTDE recipe rejected by the controller (recipe id 0)")]
    Rejected,
    /// A value does not match its recipe field's type.
    #[error("value for RTDE field {variable:?} is {got}, recipe says {expected}")]
    TypeMismatch {
        /// The field.
        variable: String,
        /// Its type in the recipe.
        expected: &'static str,
        /// The type given.
        got: &'static str,
    },
}

/// A negotiated recipe: its id and its fields in order, each with its type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recipe {
    /// Recipe id, as returned by the controller (never 0).
    pub id: u8,
    /// `(name, type)` in recipe order.
    pub fields: Vec<(String, DataType)>,
}

impl Recipe {
    /// Builds a recipe from the requested names and the controller's reply, turning the first
    /// `NOT_FOUND`/`IN_USE` into an error that names the variable.
    pub fn from_reply(
        recipe_id: u8,
        variables: &[String],
        types: &[FieldType],
    ) -> Result<Recipe, RecipeError> {
        if variables.len() != types.len() {
            return Err(RecipeError::CountMismatch {
                expected: variables.len(),
                got: types.len(),
            });
        }
        let mut fields = Vec::with_capacity(variables.len());
        for (name, t) in variables.iter().zip(types) {
            match t {
                FieldType::Known(dt) => fields.push((name.clone(), *dt)),
                FieldType::NotFound => {
                    return Err(RecipeError::NotFound {
                        variable: name.clone(),
                    });
                }
                FieldType::InUse => {
                    return Err(RecipeError::InUse {
                        variable: name.clone(),
                    });
                }
            }
        }
        if recipe_id == 0 {
            return Err(RecipeError::Rejected);
        }
        Ok(Recipe {
            id: recipe_id,
            fields,
        })
    }

    /// Bytes of one data payload for this recipe (recipe id excluded).
    pub fn payload_len(&self) -> usize {
        self.fields.iter().map(|(_, t)| t.size()).sum()
    }

    /// Position of a field by name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|(n, _)| n == name)
    }

    /// Decodes a data payload; its size must be exactly [`Recipe::payload_len`] (URCL fails a
    /// package that is not fully consumed, `rtde_parser.cpp`).
    pub fn decode(&self, payload: &[u8]) -> Result<Vec<Value>, DecodeError> {
        exact_len("RTDE data payload", payload, self.payload_len())?;
        let mut values = Vec::with_capacity(self.fields.len());
        let mut pos = 0;
        for (_, t) in &self.fields {
            values.push(Value::decode_exact(*t, &payload[pos..pos + t.size()]));
            pos += t.size();
        }
        Ok(values)
    }

    /// Packs `values` (one per field, in order) into a data package for this recipe.
    pub fn encode(&self, values: &[Value]) -> Result<DataPackage, RecipeError> {
        if values.len() != self.fields.len() {
            return Err(RecipeError::CountMismatch {
                expected: self.fields.len(),
                got: values.len(),
            });
        }
        let mut payload = Vec::with_capacity(self.payload_len());
        for ((name, t), v) in self.fields.iter().zip(values) {
            if v.data_type() != *t {
                return Err(RecipeError::TypeMismatch {
                    variable: name.clone(),
                    expected: t.name(),
                    got: v.data_type().name(),
                });
            }
            v.encode(&mut payload);
        }
        Ok(DataPackage {
            recipe_id: Some(self.id),
            payload,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rtde::test_vectors::{hex, roundtrip_reply, roundtrip_request, with_ascii};
    use crate::rtde::{ProtocolVersion, Reply, Request};

    #[test]
    fn golden_setup_outputs_v1_and_rejected() {
        let r = roundtrip_request(
            &with_ascii("00 15 4f", "actual_q,actual_qd"),
            ProtocolVersion::V1,
        );
        assert_eq!(
            r,
            Request::SetupOutputs {
                frequency_hz: None,
                variables: vec!["actual_q".into(), "actual_qd".into()]
            }
        );
        let body = with_ascii("00 00 4f 00", "NOT_FOUND,VECTOR6D");
        let mut framed = body.clone();
        framed[1] = body.len() as u8;
        let reply = roundtrip_reply(&framed, ProtocolVersion::V2);
        let Reply::SetupOutputs {
            recipe_id: Some(0),
            types,
        } = reply
        else {
            panic!("expected a rejected O reply, got {reply:?}")
        };
        let err = Recipe::from_reply(0, &["bogus".into(), "actual_q".into()], &types)
            .expect_err("NOT_FOUND rejects the recipe");
        assert_eq!(
            err,
            RecipeError::NotFound {
                variable: "bogus".into()
            }
        );
        assert!(err.to_string().contains("bogus"));
    }

    #[test]
    fn golden_setup_inputs_and_in_use() {
        let r = roundtrip_request(
            &with_ascii("00 2a 49", "speed_slider_mask,speed_slider_fraction"),
            ProtocolVersion::V2,
        );
        assert!(matches!(r, Request::SetupInputs { ref variables } if variables.len() == 2));
        let mut reply = with_ascii("00 00 49 01", "UINT32,DOUBLE");
        reply[1] = reply.len() as u8;
        roundtrip_reply(&reply, ProtocolVersion::V2);
        let mut in_use = with_ascii("00 00 49 00", "IN_USE,IN_USE");
        in_use[1] = in_use.len() as u8;
        let Reply::SetupInputs { recipe_id, types } = roundtrip_reply(&in_use, ProtocolVersion::V2)
        else {
            panic!("expected an I reply")
        };
        let err =
            Recipe::from_reply(recipe_id, &["a".into(), "b".into()], &types).expect_err("IN_USE");
        assert_eq!(
            err,
            RecipeError::InUse {
                variable: "a".into()
            }
        );
    }

    #[test]
    fn golden_data_package() {
        let bytes = hex("00 08 55 01 00 00 00 01");
        let Request::Data(d) = roundtrip_request(&bytes, ProtocolVersion::V2) else {
            panic!("expected U")
        };
        let recipe = Recipe {
            id: 1,
            fields: vec![("speed_slider_mask".into(), DataType::Uint32)],
        };
        assert_eq!(
            recipe.decode(&d.payload).expect("payload fits"),
            vec![Value::Uint32(1)]
        );
        assert_eq!(recipe.encode(&[Value::Uint32(1)]).expect("types match"), d);
    }

    #[test]
    fn output_data_timestamp_actual_q_is_60_bytes() {
        let recipe = Recipe {
            id: 1,
            fields: vec![
                ("timestamp".into(), DataType::Double),
                ("actual_q".into(), DataType::Vector6d),
            ],
        };
        let d = recipe
            .encode(&[
                Value::Double(41.5),
                Value::Vector6d([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
            ])
            .expect("types match");
        let mut out = Vec::new();
        Reply::Data(d).encode(&mut out);
        assert_eq!(out.len(), 60);
        assert_eq!(&out[..4], &hex("00 3c 55 01")[..]);
        assert_eq!(&out[4..12], &41.5f64.to_be_bytes());
    }

    #[test]
    fn malformed_payload_gives_named_error() {
        let recipe = Recipe {
            id: 1,
            fields: vec![("timestamp".into(), DataType::Double)],
        };
        assert_eq!(
            recipe.decode(&[0; 7]),
            Err(DecodeError::Truncated {
                what: "RTDE data payload",
                expected: 8,
                got: 7
            })
        );
    }
}
