//! Reading one operator of a [`Graph`]: its tensors' shapes and constants, with errors naming it.

use tract_tflite::tflite::TensorType;

use crate::tflite::{Graph, OpDef};

/// Why a graph cannot be run by the native engine.
#[derive(Debug)]
pub enum PlanError {
    /// An operator the native engine does not implement (or implements only in part).
    Unsupported {
        /// Operator index in the graph.
        index: usize,
        /// The operator and what about it is unsupported.
        op: String,
    },
    /// The graph is inconsistent (shapes, constants, tensor kinds).
    Bad(String),
}

/// One operator of a graph being planned.
pub struct Ctx<'a> {
    /// The graph.
    pub g: &'a Graph,
    /// Operator index.
    pub index: usize,
    /// The operator.
    pub op: &'a OpDef,
}

impl Ctx<'_> {
    /// The operator's builtin name, e.g. "CONV_2D".
    pub fn name(&self) -> String {
        format!("{:?}", self.op.code)
    }

    /// An inconsistency at this operator.
    pub fn bad(&self, reason: impl std::fmt::Display) -> PlanError {
        PlanError::Bad(format!(
            "operator {} ({}): {reason}",
            self.index,
            self.name()
        ))
    }

    /// This operator is (in this form) not supported.
    pub fn unsupported(&self, what: impl std::fmt::Display) -> PlanError {
        PlanError::Unsupported {
            index: self.index,
            op: format!("{} {what}", self.name()),
        }
    }

    /// Tensor index of input `i`.
    pub fn input(&self, i: usize) -> Result<usize, PlanError> {
        self.op.inputs.get(i).map(|&t| t as usize).ok_or_else(|| {
            self.bad(format!(
                "has {} inputs, needs input {i}",
                self.op.inputs.len()
            ))
        })
    }

    /// Tensor index of the single output.
    pub fn output(&self) -> Result<usize, PlanError> {
        match self.op.outputs.as_slice() {
            &[t] => Ok(t as usize),
            other => Err(self.bad(format!("has {} outputs, expected 1", other.len()))),
        }
    }

    /// The shape of tensor `t`.
    pub fn shape(&self, t: usize) -> Vec<usize> {
        self.g.tensors[t]
            .shape
            .iter()
            .map(|&d| d as usize)
            .collect()
    }

    /// The shape of tensor `t`, which must be of rank 4 (NHWC).
    pub fn shape4(&self, t: usize) -> Result<[usize; 4], PlanError> {
        let shape = self.shape(t);
        <[usize; 4]>::try_from(shape.as_slice()).map_err(|_| {
            self.bad(format!(
                "tensor {} has shape {shape:?}, expected rank 4",
                self.g.tensors[t].name
            ))
        })
    }

    /// Tensor `t` as a float activation (computed at run time): its index.
    pub fn activation(&self, t: usize) -> Result<usize, PlanError> {
        let def = &self.g.tensors[t];
        if def.data.is_some() {
            return Err(self.unsupported(format!("with constant input {}", def.name)));
        }
        if def.dtype != TensorType::FLOAT32 {
            return Err(self.unsupported(format!("with {:?} input {}", def.dtype, def.name)));
        }
        Ok(t)
    }

    fn constant(&self, t: usize, dtype: TensorType) -> Result<&[u8], PlanError> {
        let def = &self.g.tensors[t];
        match &def.data {
            Some(d) if def.dtype == dtype => Ok(d),
            _ => Err(self.bad(format!("tensor {} is not a {dtype:?} constant", def.name))),
        }
    }

    /// The float32 constant `t`.
    pub fn f32s(&self, t: usize) -> Result<Vec<f32>, PlanError> {
        Ok(self
            .constant(t, TensorType::FLOAT32)?
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    /// The int32 constant `t`.
    pub fn i32s(&self, t: usize) -> Result<Vec<i32>, PlanError> {
        Ok(self
            .constant(t, TensorType::INT32)?
            .chunks_exact(4)
            .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    /// Fails unless tensor `t` has shape `expected` (what this operator computes).
    pub fn check_shape(&self, t: usize, expected: &[usize]) -> Result<(), PlanError> {
        let shape = self.shape(t);
        if shape != expected {
            return Err(self.bad(format!(
                "tensor {} has shape {shape:?}, the operator gives {expected:?}",
                self.g.tensors[t].name
            )));
        }
        Ok(())
    }
}
