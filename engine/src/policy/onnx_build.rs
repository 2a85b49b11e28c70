//! Feed-forward ReLU networks written as ONNX bytes, for evaders built in Rust (and for the
//! tests and benchmarks of the ONNX runtime): `Gemm` layers, `Relu` between them, one float32
//! input `obs` of `[batch, size]` and one output `out`.

use prost::Message;
use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::pb::tensor_shape_proto::{dimension::Value as Dim, Dimension};
use tract_onnx::pb::type_proto::{Tensor as TensorType, Value as TypeValue};
use tract_onnx::pb::{
    GraphProto, ModelProto, NodeProto, OperatorSetIdProto, TensorProto, TensorShapeProto, TypeProto, ValueInfoProto,
};

/// One layer `x W + b`: `weights` holds `inputs x outputs` numbers, row by row.
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    pub inputs: usize,
    pub outputs: usize,
    pub weights: Vec<f32>,
    pub bias: Vec<f32>,
}

/// A float32 tensor description of `dims` (None: the symbolic `batch`).
pub fn value_info(name: &str, elem_type: DataType, dims: &[Option<i64>]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(d.map_or_else(|| Dim::DimParam("batch".into()), Dim::DimValue)),
            ..Default::default()
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(TypeValue::TensorType(TensorType {
                elem_type: elem_type as i32,
                shape: Some(TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn node(op: &str, inputs: &[&str], output: &str) -> NodeProto {
    NodeProto {
        op_type: op.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        ..Default::default()
    }
}

/// The model of `layers` (each one's inputs the last one's outputs) reading `input`.
pub fn feed_forward_with_input(input: ValueInfoProto, layers: &[Dense]) -> ModelProto {
    let mut nodes = Vec::new();
    let mut initializer = Vec::new();
    let mut prev = input.name.clone();
    for (i, layer) in layers.iter().enumerate() {
        assert_eq!(layer.weights.len(), layer.inputs * layer.outputs, "layer {i}: inputs x outputs weights");
        assert_eq!(layer.bias.len(), layer.outputs, "layer {i}: one bias per output");
        let (w, b, z) = (format!("w{i}"), format!("b{i}"), format!("z{i}"));
        let tensor = |name: &str, dims: Vec<i64>, values: &[f32]| TensorProto {
            name: name.into(),
            dims,
            data_type: DataType::Float as i32,
            float_data: values.to_vec(),
            ..Default::default()
        };
        initializer.push(tensor(&w, vec![layer.inputs as i64, layer.outputs as i64], &layer.weights));
        initializer.push(tensor(&b, vec![layer.outputs as i64], &layer.bias));
        nodes.push(node("Gemm", &[&prev, &w, &b], &z));
        prev = z;
        if i + 1 < layers.len() {
            nodes.push(node("Relu", &[&prev], &format!("a{i}")));
            prev = format!("a{i}");
        }
    }
    nodes.push(node("Identity", &[&prev], "out"));
    let outputs = layers.last().map(|l| l.outputs as i64);
    let graph = GraphProto {
        name: "policy".into(),
        node: nodes,
        initializer,
        input: vec![input],
        output: vec![value_info("out", DataType::Float, &[None, outputs])],
        ..Default::default()
    };
    ModelProto {
        ir_version: 8,
        producer_name: "pegq".into(),
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: 17 }],
        graph: Some(graph),
        ..Default::default()
    }
}

/// The ONNX bytes of `layers` over a float32 input `[batch, input_size]` (None: symbolic).
pub fn feed_forward(input_size: Option<usize>, layers: &[Dense]) -> Vec<u8> {
    let input = value_info("obs", DataType::Float, &[None, input_size.map(|s| s as i64)]);
    feed_forward_with_input(input, layers).encode_to_vec()
}

/// A network of `sizes` (input first, output last) with fixed pseudo-random weights from
/// `seed`, scaled by 1 / sqrt(inputs): a stand-in for a trained evader of that shape.
pub fn random_network(sizes: &[usize], seed: u64, symbolic_input: bool) -> Vec<u8> {
    let mut x = seed ^ 0x2545_f491_4f6c_dd1d;
    let mut draw = |n: usize, scale: f32| -> Vec<f32> {
        (0..n)
            .map(|_| {
                // xorshift64: reproducible, dependency-free.
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 2.0 * scale
            })
            .collect()
    };
    let layers: Vec<Dense> = sizes
        .windows(2)
        .map(|w| Dense {
            inputs: w[0],
            outputs: w[1],
            weights: draw(w[0] * w[1], 1.0 / (w[0] as f32).sqrt()),
            bias: draw(w[1], 0.1),
        })
        .collect();
    feed_forward((!symbolic_input).then_some(sizes[0]), &layers)
}
