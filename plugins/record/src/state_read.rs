//! A state message as the reader parses it: at most [`MAX_STATE_COUNT`] values, so a corrupt
//! or crafted message (`[0,0,0,…]` up to the record length limit) cannot make the parser grow
//! a vector far beyond the run's state count; `null` (a non-finite value) reads as NaN.

use serde::de::{Deserializer, SeqAccess, Visitor};
use serde::Deserialize;

use crate::summary_read::MAX_STATE_COUNT;

#[derive(Deserialize)]
pub(crate) struct BoundedState {
    pub step: u64,
    pub x: BoundedF64s,
}

pub(crate) struct BoundedF64s(pub Vec<f64>);

impl<'de> Deserialize<'de> for BoundedF64s {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Values;
        impl<'de> Visitor<'de> for Values {
            type Value = BoundedF64s;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "an array of at most {MAX_STATE_COUNT} numbers or nulls")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut x = Vec::new();
                while let Some(v) = seq.next_element::<Option<f64>>()? {
                    if x.len() == MAX_STATE_COUNT {
                        return Err(serde::de::Error::invalid_length(x.len() + 1, &self));
                    }
                    x.push(v.unwrap_or(f64::NAN));
                }
                Ok(BoundedF64s(x))
            }
        }
        d.deserialize_seq(Values)
    }
}
