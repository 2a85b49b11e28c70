//! candle: decisions of /tmp/onnx/mlp64x5.onnx (make_model.py) against onnxruntime's, and one
//! decision timed in a loop.

use std::collections::HashMap;
use std::time::Instant;
use candle_core::{Device, Tensor};

fn main() -> candle_core::Result<()> {
    let xs: Vec<f32> = std::fs::read("/tmp/onnx/x.f32")?.chunks(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    let ys: Vec<f32> = std::fs::read("/tmp/onnx/y.f32")?.chunks(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    let t0 = Instant::now();
    let model = candle_onnx::read_file("/tmp/onnx/mlp64x5.onnx")?;
    let graph = model.graph.as_ref().unwrap();
    println!("load {:?}", t0.elapsed());
    let dev = Device::Cpu;
    let mut maxdiff = 0f32;
    let mut agree = 0;
    for i in 0..1000 {
        let input = Tensor::from_slice(&xs[i * 23..(i + 1) * 23], (1, 23), &dev)?;
        let mut inputs = HashMap::new();
        inputs.insert("obs".to_string(), input);
        let out = candle_onnx::simple_eval(&model, inputs)?;
        let v: Vec<f32> = out["scores"].flatten_all()?.to_vec1()?;
        let want = &ys[i * 4..(i + 1) * 4];
        for k in 0..4 { maxdiff = maxdiff.max((v[k] - want[k]).abs()); }
        let am = |s: &[f32]| (0..4).max_by(|&a, &b| s[a].partial_cmp(&s[b]).unwrap()).unwrap();
        if am(&v) == am(want) { agree += 1; }
    }
    println!("max |diff| {maxdiff:e}, argmax agree {agree}/1000 ({} nodes)", graph.node.len());
    let n = 50_000;
    let t = Instant::now();
    let mut sink = 0f32;
    for i in 0..n {
        let j = i % 1000;
        let input = Tensor::from_slice(&xs[j * 23..(j + 1) * 23], (1, 23), &dev)?;
        let mut inputs = HashMap::new();
        inputs.insert("obs".to_string(), input);
        let out = candle_onnx::simple_eval(&model, inputs)?;
        sink += out["scores"].flatten_all()?.to_vec1::<f32>()?[0];
    }
    println!("candle decision: {:.2} us ({sink})", t.elapsed().as_secs_f64() * 1e6 / n as f64);
    Ok(())
}
