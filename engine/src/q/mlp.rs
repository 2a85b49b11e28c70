//! A small multilayer perceptron Q(x) over the 4 features of an action pair: hidden layers of
//! tanh or ReLU units and one linear output. Plain f64 loops over one flat parameter vector, in
//! a fixed order of operations, so a seed gives the same bits on any machine and thread count
//! (docs/performance.md has the measurements behind computing it by hand).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::params::ParamError;
use crate::rng::EngineRng;

/// Features of one (pursuer action, evader action) pair: the network's input.
pub const INPUTS: usize = 4;
/// Hidden layers a network may have.
pub const MAX_HIDDEN_LAYERS: usize = 4;
/// Units a hidden layer may have.
pub const MAX_HIDDEN_UNITS: usize = 256;

/// The nonlinearity of the hidden layers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    Tanh,
    /// The default: as in DQN practice, and the cheaper to play (docs/performance.md).
    #[default]
    Relu,
}

impl Activation {
    #[inline]
    fn apply(self, z: f64) -> f64 {
        match self {
            Activation::Tanh => tanh(z),
            Activation::Relu => z.max(0.0),
        }
    }

    /// The derivative at the pre-activation `z`, given the activation `a` it gave.
    #[inline]
    fn derivative(self, z: f64, a: f64) -> f64 {
        match self {
            Activation::Tanh => 1.0 - a * a,
            Activation::Relu => {
                if z > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }
}

/// tanh in plain arithmetic (no library call, so the loop over a layer's units stays open
/// to the compiler): tanh|z| = -m / (2 + m) with m = expm1(-2|z|), and expm1 by the usual
/// reduction e^-t = 2^-k e^-r (|r| <= ln2 / 2, Cody and Waite's two-part ln 2) and a degree-13
/// Taylor polynomial of expm1(-r). Within a few ulps of tanh everywhere, and the same bits
/// on every machine.
#[inline]
fn tanh(z: f64) -> f64 {
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // Adding 1.5 * 2^52 rounds to the nearest integer.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // Beyond |z| = 20, tanh is 1 to double precision.
    let t = (2.0 * z.abs()).min(40.0);
    let rounded = t * std::f64::consts::LOG2_E + ROUND;
    let k = rounded - ROUND;
    // The integer k from the bits of the rounded sum (no float-to-integer conversion, so the
    // loop vectorizes): they are ROUND's plus k.
    let k_bits = rounded.to_bits().wrapping_sub(ROUND.to_bits());
    let v = -((t - k * LN2_HI) - k * LN2_LO);
    // expm1(v) = v + v^2/2! + ... + v^13/13!
    let mut p = 1.0 / 6_227_020_800.0;
    for d in [479_001_600.0, 39_916_800.0, 3_628_800.0, 362_880.0, 40_320.0, 5_040.0, 720.0, 120.0, 24.0, 6.0, 2.0, 1.0]
    {
        p = p * v + 1.0 / d;
    }
    let p = p * v;
    let scale = f64::from_bits(1023u64.wrapping_sub(k_bits) << 52);
    let m = scale * p + (scale - 1.0);
    (-m / (2.0 + m)).copysign(z)
}

/// Check the widths of the hidden layers: 1 to 4 layers of 1 to 256 units.
pub fn check_hidden(hidden: &[usize]) -> Result<(), ParamError> {
    if hidden.is_empty() || hidden.len() > MAX_HIDDEN_LAYERS {
        return Err(ParamError::new(
            "hidden",
            format!("must list 1 to {MAX_HIDDEN_LAYERS} layer widths, got {}", hidden.len()),
        ));
    }
    if let Some(w) = hidden.iter().find(|w| !(1..=MAX_HIDDEN_UNITS).contains(*w)) {
        return Err(ParamError::new("hidden", format!("every width must be from 1 to {MAX_HIDDEN_UNITS}, got {w}")));
    }
    Ok(())
}

/// The network: layer sizes (inputs, hidden..., 1) and every weight and bias in one vector,
/// layer by layer: each layer's weights input by input (the weights from input i to every
/// output side by side, so the forward pass adds into every output at once, lane by lane)
/// and then its biases.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    activation: Activation,
    params: Vec<f64>,
}

/// Buffers of one forward (and backward) pass, reused across calls.
#[derive(Clone, Debug, Default)]
pub struct MlpScratch {
    /// Pre-activations and activations of each hidden layer, back to back.
    z: Vec<f64>,
    a: Vec<f64>,
    /// The error signal of the layer being back-propagated and of the one below it.
    delta: Vec<f64>,
    below: Vec<f64>,
}

impl Mlp {
    /// A network with `hidden` layer widths, weights drawn uniformly in +-sqrt(6 / (in + out))
    /// (Glorot) from `rng`, biases zero.
    pub fn new(hidden: &[usize], activation: Activation, rng: &mut EngineRng) -> Result<Self, ParamError> {
        check_hidden(hidden)?;
        let mut sizes = Vec::with_capacity(hidden.len() + 2);
        sizes.push(INPUTS);
        sizes.extend_from_slice(hidden);
        sizes.push(1);
        let mut params = Vec::with_capacity(param_count(&sizes));
        for pair in sizes.windows(2) {
            let (inputs, outputs) = (pair[0], pair[1]);
            let limit = (6.0 / (inputs + outputs) as f64).sqrt();
            for _ in 0..inputs * outputs {
                params.push(rng.random_range(-limit..limit));
            }
            params.extend(std::iter::repeat_n(0.0, outputs));
        }
        Ok(Mlp { sizes, activation, params })
    }

    /// A network from its layers (as `layers()` gives them); checked.
    pub fn from_layers(layers: &[Layer], activation: Activation) -> Result<Self, ParamError> {
        let mut sizes = vec![INPUTS];
        let mut params = Vec::new();
        for (k, layer) in layers.iter().enumerate() {
            let inputs = *sizes.last().expect("starts with the inputs");
            let outputs = layer.bias.len();
            if outputs == 0 || layer.weights.len() != outputs || layer.weights.iter().any(|row| row.len() != inputs) {
                return Err(ParamError::new(
                    "q.layers",
                    format!("layer {k} must have one row of {inputs} weights per bias (got {} biases)", outputs),
                ));
            }
            for i in 0..inputs {
                params.extend(layer.weights.iter().map(|row| row[i]));
            }
            params.extend_from_slice(&layer.bias);
            sizes.push(outputs);
        }
        if sizes.len() < 3 || *sizes.last().expect("nonempty") != 1 {
            return Err(ParamError::new("q.layers", "a network has hidden layers and ends in one output"));
        }
        check_hidden(&sizes[1..sizes.len() - 1]).map_err(|e| ParamError::new("q.layers", e.message))?;
        if let Some(v) = params.iter().find(|v| !v.is_finite()) {
            return Err(ParamError::new(
                "q.layers",
                format!("every weight must be a finite number, got {}", crate::params::shown(*v)),
            ));
        }
        Ok(Mlp { sizes, activation, params })
    }

    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// Widths of the hidden layers.
    pub fn hidden(&self) -> &[usize] {
        &self.sizes[1..self.sizes.len() - 1]
    }

    pub fn params(&self) -> &[f64] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [f64] {
        &mut self.params
    }

    /// The layers as nested rows, for storing and showing.
    pub fn layers(&self) -> Vec<Layer> {
        let mut offset = 0;
        self.sizes
            .windows(2)
            .map(|pair| {
                let (inputs, outputs) = (pair[0], pair[1]);
                let weights = (0..outputs)
                    .map(|o| (0..inputs).map(|i| self.params[offset + i * outputs + o]).collect())
                    .collect();
                offset += inputs * outputs;
                let bias = self.params[offset..offset + outputs].to_vec();
                offset += outputs;
                Layer { weights, bias }
            })
            .collect()
    }

    /// Q(x).
    pub fn value(&self, x: &[f64; INPUTS], scratch: &mut MlpScratch) -> f64 {
        self.forward(x, scratch)
    }

    /// Q at each of `xs`, into `out`: the same bits as [`Mlp::value`] of each, computed layer
    /// by layer for all of them at once (every unit's activation of every input in one loop).
    pub fn values(&self, xs: &[[f64; INPUTS]], out: &mut [f64], s: &mut MlpScratch) {
        let batch = xs.len();
        let layers = self.sizes.len() - 1;
        let mut offset = 0;
        // s.a holds the previous layer's activations, input by input; s.z the next layer's.
        s.a.clear();
        for x in xs {
            s.a.extend_from_slice(x);
        }
        for l in 0..layers {
            let (inputs, outputs) = (self.sizes[l], self.sizes[l + 1]);
            let weights = &self.params[offset..offset + inputs * outputs];
            let bias = &self.params[offset + inputs * outputs..offset + inputs * outputs + outputs];
            offset += inputs * outputs + outputs;
            if l + 1 == layers {
                for (b, q) in out.iter_mut().enumerate().take(batch) {
                    *q = dot(weights, &s.a[b * inputs..(b + 1) * inputs]) + bias[0];
                }
                return;
            }
            s.z.clear();
            for b in 0..batch {
                s.z.extend_from_slice(bias);
                let z = &mut s.z[b * outputs..(b + 1) * outputs];
                for (i, xi) in s.a[b * inputs..(b + 1) * inputs].iter().enumerate() {
                    for (zo, w) in z.iter_mut().zip(&weights[i * outputs..(i + 1) * outputs]) {
                        *zo += w * xi;
                    }
                }
            }
            let activation = self.activation;
            s.z.iter_mut().for_each(|z| *z = activation.apply(*z));
            std::mem::swap(&mut s.a, &mut s.z);
        }
    }

    /// Q(x), with dQ/dtheta written to `gradient` (one entry per parameter, in their order).
    pub fn value_and_gradient(&self, x: &[f64; INPUTS], scratch: &mut MlpScratch, gradient: &mut [f64]) -> f64 {
        let q = self.forward(x, scratch);
        self.backward(x, scratch, gradient);
        q
    }

    /// The forward pass, keeping every hidden layer's pre-activations and activations.
    fn forward(&self, x: &[f64; INPUTS], s: &mut MlpScratch) -> f64 {
        let hidden_units: usize = self.hidden().iter().sum();
        s.z.resize(hidden_units, 0.0);
        s.a.resize(hidden_units, 0.0);
        let layers = self.sizes.len() - 1;
        let (mut offset, mut at) = (0, 0);
        for l in 0..layers {
            let (inputs, outputs) = (self.sizes[l], self.sizes[l + 1]);
            let weights = &self.params[offset..offset + inputs * outputs];
            let bias = &self.params[offset + inputs * outputs..offset + inputs * outputs + outputs];
            offset += inputs * outputs + outputs;
            let (done, rest) = s.a.split_at_mut(at);
            let input: &[f64] = if l == 0 { x } else { &done[at - inputs..] };
            if l + 1 == layers {
                return dot(weights, input) + bias[0];
            }
            let z = &mut s.z[at..at + outputs];
            z.copy_from_slice(bias);
            for (i, xi) in input.iter().enumerate() {
                for (zo, w) in z.iter_mut().zip(&weights[i * outputs..(i + 1) * outputs]) {
                    *zo += w * xi;
                }
            }
            for (a, z) in rest[..outputs].iter_mut().zip(z.iter()) {
                *a = self.activation.apply(*z);
            }
            at += outputs;
        }
        unreachable!("a network ends in its output layer")
    }

    /// dQ/dtheta after `forward(x)`.
    fn backward(&self, x: &[f64; INPUTS], s: &mut MlpScratch, gradient: &mut [f64]) {
        debug_assert_eq!(gradient.len(), self.params.len());
        let layers = self.sizes.len() - 1;
        // Where each layer's parameters start, and the first unit of each hidden layer.
        let mut param_offsets = Vec::with_capacity(layers);
        let mut unit_offsets = Vec::with_capacity(layers);
        let (mut p, mut u) = (0, 0);
        for l in 0..layers {
            param_offsets.push(p);
            unit_offsets.push(u);
            p += self.sizes[l] * self.sizes[l + 1] + self.sizes[l + 1];
            if l + 1 < layers {
                u += self.sizes[l + 1];
            }
        }
        s.delta.clear();
        s.delta.push(1.0); // dQ/dQ at the output
        for l in (0..layers).rev() {
            let (inputs, outputs) = (self.sizes[l], self.sizes[l + 1]);
            let offset = param_offsets[l];
            let below_start = if l == 0 { 0 } else { unit_offsets[l - 1] };
            let input: &[f64] = if l == 0 { x } else { &s.a[below_start..below_start + inputs] };
            for (i, xi) in input.iter().enumerate() {
                for (g, d) in gradient[offset + i * outputs..offset + (i + 1) * outputs].iter_mut().zip(&s.delta) {
                    *g = d * xi;
                }
            }
            gradient[offset + inputs * outputs..offset + inputs * outputs + outputs].copy_from_slice(&s.delta);
            if l == 0 {
                break;
            }
            // The error signal of the layer below: W^T delta times the activation's slope.
            let weights = &self.params[offset..offset + inputs * outputs];
            s.below.clear();
            for i in 0..inputs {
                let back = dot(&weights[i * outputs..(i + 1) * outputs], &s.delta);
                let (z, a) = (s.z[below_start + i], s.a[below_start + i]);
                s.below.push(back * self.activation.derivative(z, a));
            }
            std::mem::swap(&mut s.delta, &mut s.below);
        }
    }
}

fn param_count(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|p| p[0] * p[1] + p[1]).sum()
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |sum, (x, y)| sum + x * y)
}

/// One layer as stored: a row of input weights per output unit, and the biases.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layer {
    pub weights: Vec<Vec<f64>>,
    pub bias: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, Stream};

    fn network(hidden: &[usize], activation: Activation, seed: u64) -> Mlp {
        let mut net = Mlp::new(hidden, activation, &mut stream(seed, 0, Stream::Weights)).unwrap();
        // Nonzero biases, so their gradients are exercised too.
        let mut rng = stream(seed, 1, Stream::Weights);
        for p in net.params_mut() {
            *p += rng.random_range(-0.1..0.1);
        }
        net
    }

    #[test]
    fn the_gradient_matches_central_differences() {
        for (hidden, activation) in
            [(vec![5], Activation::Tanh), (vec![8, 6], Activation::Tanh), (vec![7, 5, 3], Activation::Relu)]
        {
            let mut net = network(&hidden, activation, 3);
            let mut rng = stream(9, 0, Stream::Weights);
            let mut scratch = MlpScratch::default();
            for _ in 0..5 {
                let x: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                let mut gradient = vec![0.0; net.params().len()];
                net.value_and_gradient(&x, &mut scratch, &mut gradient);
                let h = 1e-6;
                for (i, analytic) in gradient.iter().enumerate() {
                    let original = net.params()[i];
                    net.params_mut()[i] = original + h;
                    let up = net.value(&x, &mut scratch);
                    net.params_mut()[i] = original - h;
                    let down = net.value(&x, &mut scratch);
                    net.params_mut()[i] = original;
                    let numeric = (up - down) / (2.0 * h);
                    let error = (numeric - analytic).abs() / numeric.abs().max(analytic.abs()).max(1e-3);
                    assert!(error < 1e-6, "{hidden:?} {activation:?} parameter {i}: {analytic} vs {numeric}");
                }
            }
        }
    }

    #[test]
    fn layers_round_trip_and_bad_shapes_are_refused() {
        let net = network(&[3, 2], Activation::Relu, 1);
        let layers = net.layers();
        assert_eq!(layers.len(), 3);
        assert_eq!((layers[0].weights.len(), layers[0].weights[0].len()), (3, 4));
        assert_eq!(Mlp::from_layers(&layers, Activation::Relu).unwrap(), net);
        let mut bad = layers.clone();
        bad[1].weights[0].pop();
        assert_eq!(Mlp::from_layers(&bad, Activation::Relu).unwrap_err().field, "q.layers");
        let mut infinite = layers;
        infinite[0].bias[0] = f64::INFINITY;
        assert!(Mlp::from_layers(&infinite, Activation::Relu).is_err());
        assert_eq!(check_hidden(&[]).unwrap_err().field, "hidden");
        assert!(check_hidden(&[257]).is_err() && check_hidden(&[1, 1, 1, 1, 1]).is_err());
    }

    #[test]
    fn a_batch_gives_the_bits_of_one_at_a_time() {
        for activation in [Activation::Tanh, Activation::Relu] {
            let net = network(&[6, 5], activation, 2);
            let mut rng = stream(3, 0, Stream::Weights);
            let xs: Vec<[f64; 4]> = (0..8).map(|_| std::array::from_fn(|_| rng.random_range(-2.0..2.0))).collect();
            let mut scratch = MlpScratch::default();
            let mut out = [0.0; 8];
            net.values(&xs, &mut out, &mut scratch);
            for (x, q) in xs.iter().zip(out) {
                assert_eq!(q.to_bits(), net.value(x, &mut scratch).to_bits());
            }
        }
    }

    #[test]
    fn tanh_is_the_librarys_to_a_few_ulps() {
        let mut rng = stream(5, 0, Stream::Weights);
        let samples = (0..20_000)
            .map(|_| rng.random_range(-25.0..25.0))
            .chain([0.0, -0.0, 1e-300, 1e-9, -3e-5, 0.5, 19.0, 1e300]);
        for z in samples {
            let (ours, libm): (f64, f64) = (tanh(z), z.tanh());
            assert!(
                (ours - libm).abs() <= 4.0 * f64::EPSILON * libm.abs().max(f64::MIN_POSITIVE),
                "tanh({z}) = {ours}, not {libm}"
            );
            assert_eq!(ours.is_sign_negative(), z.is_sign_negative());
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_network() {
        let a = Mlp::new(&[32, 32], Activation::Tanh, &mut stream(4, 0, Stream::Weights)).unwrap();
        let b = Mlp::new(&[32, 32], Activation::Tanh, &mut stream(4, 0, Stream::Weights)).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.params().len(), 4 * 32 + 32 + 32 * 32 + 32 + 32 + 1);
    }
}
