//! A TFLite model's main subgraph read into plain Rust values, so that it can be edited.

use tract_tflite::tflite::{
    self, AddOptionsArgs, BuiltinOperator, BuiltinOptions, ConcatenationOptionsArgs,
    Conv2DOptionsArgs, DepthwiseConv2DOptionsArgs, FullyConnectedOptionsArgs, MulOptionsArgs,
    Pool2DOptionsArgs, ReducerOptionsArgs, ResizeBilinearOptionsArgs, TensorType,
};

/// Why a file could not be read as a float TFLite model.
pub type ReadError = String;

/// One tensor: its shape, element type and constant data (None for activations).
pub struct TensorDef {
    pub name: String,
    pub shape: Vec<i32>,
    pub dtype: TensorType,
    pub data: Option<Vec<u8>>,
}

impl TensorDef {
    /// Number of elements (product of the shape).
    pub fn elements(&self) -> usize {
        self.shape.iter().map(|&d| d.max(0) as usize).product()
    }
}

/// The builtin options of the operators these models use (and the edits add).
pub enum Options {
    None,
    Add(AddOptionsArgs),
    Mul(MulOptionsArgs),
    Conv2D(Conv2DOptionsArgs),
    DepthwiseConv2D(DepthwiseConv2DOptionsArgs),
    FullyConnected(FullyConnectedOptionsArgs),
    Reducer(ReducerOptionsArgs),
    Pool2D(Pool2DOptionsArgs),
    Concatenation(ConcatenationOptionsArgs),
    Pad,
    ResizeBilinear(ResizeBilinearOptionsArgs),
}

/// One operator: builtin code, tensor indices in and out, options.
pub struct OpDef {
    pub code: BuiltinOperator,
    pub inputs: Vec<i32>,
    pub outputs: Vec<i32>,
    pub options: Options,
}

/// The main subgraph of a model.
pub struct Graph {
    pub tensors: Vec<TensorDef>,
    pub ops: Vec<OpDef>,
    pub inputs: Vec<i32>,
    pub outputs: Vec<i32>,
}

fn element_size(dtype: TensorType) -> Option<usize> {
    match dtype {
        TensorType::FLOAT32 | TensorType::INT32 => Some(4),
        TensorType::FLOAT16 => Some(2),
        TensorType::INT64 => Some(8),
        _ => None,
    }
}

fn builtin_code(code: tflite::OperatorCode) -> BuiltinOperator {
    let deprecated = code.deprecated_builtin_code() as i32;
    if deprecated == BuiltinOperator::PLACEHOLDER_FOR_GREATER_OP_CODES.0 {
        code.builtin_code()
    } else {
        BuiltinOperator(deprecated)
    }
}

fn read_options(op: &tflite::Operator) -> Result<Options, ReadError> {
    let missing = || {
        format!(
            "operator options {:?} are missing",
            op.builtin_options_type()
        )
    };
    Ok(match op.builtin_options_type() {
        BuiltinOptions::NONE => Options::None,
        BuiltinOptions::AddOptions => {
            let o = op.builtin_options_as_add_options().ok_or_else(missing)?;
            Options::Add(AddOptionsArgs {
                fused_activation_function: o.fused_activation_function(),
                pot_scale_int16: o.pot_scale_int16(),
            })
        }
        BuiltinOptions::MulOptions => {
            let o = op.builtin_options_as_mul_options().ok_or_else(missing)?;
            Options::Mul(MulOptionsArgs {
                fused_activation_function: o.fused_activation_function(),
            })
        }
        BuiltinOptions::Conv2DOptions => {
            let o = op
                .builtin_options_as_conv_2_doptions()
                .ok_or_else(missing)?;
            Options::Conv2D(Conv2DOptionsArgs {
                padding: o.padding(),
                stride_w: o.stride_w(),
                stride_h: o.stride_h(),
                fused_activation_function: o.fused_activation_function(),
                dilation_w_factor: o.dilation_w_factor(),
                dilation_h_factor: o.dilation_h_factor(),
            })
        }
        BuiltinOptions::DepthwiseConv2DOptions => {
            let o = op
                .builtin_options_as_depthwise_conv_2_doptions()
                .ok_or_else(missing)?;
            Options::DepthwiseConv2D(DepthwiseConv2DOptionsArgs {
                padding: o.padding(),
                stride_w: o.stride_w(),
                stride_h: o.stride_h(),
                depth_multiplier: o.depth_multiplier(),
                fused_activation_function: o.fused_activation_function(),
                dilation_w_factor: o.dilation_w_factor(),
                dilation_h_factor: o.dilation_h_factor(),
            })
        }
        BuiltinOptions::FullyConnectedOptions => {
            let o = op
                .builtin_options_as_fully_connected_options()
                .ok_or_else(missing)?;
            Options::FullyConnected(FullyConnectedOptionsArgs {
                fused_activation_function: o.fused_activation_function(),
                weights_format: o.weights_format(),
                keep_num_dims: o.keep_num_dims(),
                asymmetric_quantize_inputs: o.asymmetric_quantize_inputs(),
            })
        }
        BuiltinOptions::ReducerOptions => {
            let o = op
                .builtin_options_as_reducer_options()
                .ok_or_else(missing)?;
            Options::Reducer(ReducerOptionsArgs {
                keep_dims: o.keep_dims(),
            })
        }
        BuiltinOptions::Pool2DOptions => {
            let o = op
                .builtin_options_as_pool_2_doptions()
                .ok_or_else(missing)?;
            Options::Pool2D(Pool2DOptionsArgs {
                padding: o.padding(),
                stride_w: o.stride_w(),
                stride_h: o.stride_h(),
                filter_width: o.filter_width(),
                filter_height: o.filter_height(),
                fused_activation_function: o.fused_activation_function(),
            })
        }
        BuiltinOptions::ConcatenationOptions => {
            let o = op
                .builtin_options_as_concatenation_options()
                .ok_or_else(missing)?;
            Options::Concatenation(ConcatenationOptionsArgs {
                axis: o.axis(),
                fused_activation_function: o.fused_activation_function(),
            })
        }
        BuiltinOptions::PadOptions => Options::Pad,
        BuiltinOptions::ResizeBilinearOptions => {
            let o = op
                .builtin_options_as_resize_bilinear_options()
                .ok_or_else(missing)?;
            Options::ResizeBilinear(ResizeBilinearOptionsArgs {
                align_corners: o.align_corners(),
                half_pixel_centers: o.half_pixel_centers(),
            })
        }
        other => return Err(format!("unsupported operator options {other:?}")),
    })
}

impl Graph {
    /// Reads (and verifies) a float TFLite flatbuffer's first subgraph.
    pub fn read(bytes: &[u8]) -> Result<Graph, ReadError> {
        let model =
            tflite::root_as_model(bytes).map_err(|e| format!("not a TFLite flatbuffer ({e})"))?;
        let codes = model.operator_codes().ok_or("no operator codes")?;
        let buffers = model.buffers().ok_or("no buffers")?;
        let subgraphs = model.subgraphs().ok_or("no subgraphs")?;
        if subgraphs.is_empty() {
            return Err("no subgraphs".into());
        }
        let main = subgraphs.get(0);
        let flat_tensors = main.tensors().ok_or("no tensors")?;
        let mut tensors = Vec::with_capacity(flat_tensors.len());
        for (i, t) in flat_tensors.iter().enumerate() {
            let name = t.name().unwrap_or_default().to_string();
            if t.quantization()
                .is_some_and(|q| q.scale().is_some_and(|s| !s.is_empty()))
            {
                return Err(format!(
                    "tensor {i} ({name}) is quantized; only float models are supported"
                ));
            }
            let shape: Vec<i32> = t.shape().map(|s| s.iter().collect()).unwrap_or_default();
            if shape.iter().any(|&d| d < 0) {
                return Err(format!("tensor {i} ({name}) has a dynamic shape {shape:?}"));
            }
            let dtype = t.type_();
            let size = element_size(dtype)
                .ok_or_else(|| format!("tensor {i} ({name}) has unsupported type {dtype:?}"))?;
            let buffer = t.buffer() as usize;
            if buffer >= buffers.len() {
                return Err(format!(
                    "tensor {i} ({name}) names buffer {buffer} of {}",
                    buffers.len()
                ));
            }
            let data = buffers
                .get(buffer)
                .data()
                .map(|d| d.bytes().to_vec())
                .filter(|d| !d.is_empty());
            let def = TensorDef {
                name,
                shape,
                dtype,
                data,
            };
            if let Some(d) = def
                .data
                .as_ref()
                .filter(|d| d.len() != def.elements() * size)
            {
                let (name, shape, need) = (&def.name, &def.shape, def.elements() * size);
                return Err(format!(
                    "tensor {i} ({name}) holds {} bytes, its shape {shape:?} needs {need}",
                    d.len()
                ));
            }
            tensors.push(def);
        }
        let index =
            |v: Option<flatbuffers::Vector<i32>>, what: &str| -> Result<Vec<i32>, ReadError> {
                let v: Vec<i32> = v.ok_or_else(|| format!("no {what}"))?.iter().collect();
                match v.iter().find(|&&t| t < 0 || t as usize >= tensors.len()) {
                    Some(bad) => Err(format!("{what} name tensor {bad} of {}", tensors.len())),
                    None => Ok(v),
                }
            };
        let mut ops = Vec::new();
        for op in main.operators().ok_or("no operators")? {
            let ix = op.opcode_index() as usize;
            if ix >= codes.len() {
                return Err(format!("operator code {ix} of {}", codes.len()));
            }
            ops.push(OpDef {
                code: builtin_code(codes.get(ix)),
                inputs: index(op.inputs(), "operator inputs")?,
                outputs: index(op.outputs(), "operator outputs")?,
                options: read_options(&op)?,
            });
        }
        Ok(Graph {
            inputs: index(main.inputs(), "subgraph inputs")?,
            outputs: index(main.outputs(), "subgraph outputs")?,
            tensors,
            ops,
        })
    }

    /// Adds a tensor and returns its index.
    pub fn add_tensor(
        &mut self,
        name: String,
        shape: Vec<i32>,
        dtype: TensorType,
        data: Option<Vec<u8>>,
    ) -> i32 {
        self.tensors.push(TensorDef {
            name,
            shape,
            dtype,
            data,
        });
        (self.tensors.len() - 1) as i32
    }
}
