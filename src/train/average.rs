//! Snapshot averaging (beyond the paper): the parameter-wise mean of the
//! weights at the last few snapshots of one training run, the "tail
//! averaging" of stochastic weight averaging (Izmailov et al. 2018). The
//! snapshots of one run lie in one basin, so their mean is a model of the
//! same kind whose score swings less from snapshot to snapshot (the held-out
//! AUROC of consecutive 1000-step snapshots differs by up to 0.05). Δ-Net
//! has LayerNorm only, no batch statistics to re-estimate after averaging.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;

use crate::error::{Error, Result};

/// The parameter-wise mean of `models` (Δ-Nets of one config, say), which
/// must have the same parameter list; the sums run in f64 in the order
/// given, so the result is the same on every run. The result lives on the
/// first model's device.
pub fn average<M: Module + Clone>(models: &[M]) -> Result<M> {
    let Some(first) = models.first() else {
        return Err(Error::invalid("average", "no models to average"));
    };
    let mut sum = Sum::default();
    for (i, model) in models.iter().enumerate() {
        sum.index = 0;
        sum.first = i == 0;
        model.visit(&mut sum);
        if sum.index != sum.values.len() || sum.extra {
            return Err(Error::invalid(
                "average",
                "the models have different parameter lists",
            ));
        }
    }
    if sum.mismatch {
        return Err(Error::invalid(
            "average",
            "the models have parameters of different sizes",
        ));
    }
    let n = models.len() as f64;
    let means = sum
        .values
        .into_iter()
        .map(|v| v.into_iter().map(|x| (x / n) as f32).collect())
        .collect();
    let mut replace = Replace { means, index: 0 };
    Ok(first.clone().map(&mut replace))
}

/// The values of a float parameter, flattened.
fn values<const D: usize>(param: &Param<Tensor<D>>) -> Vec<f32> {
    param
        .val()
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("float parameters convert to f32")
}

/// Running sums of every float parameter, in the module's visiting order.
/// The first model visited sets the parameter list; a later one with more
/// parameters sets `extra`, one with fewer leaves `index` short of it.
#[derive(Default)]
struct Sum {
    values: Vec<Vec<f64>>,
    index: usize,
    first: bool,
    extra: bool,
    mismatch: bool,
}

impl ModuleVisitor for Sum {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let data = values(param);
        if self.index == self.values.len() {
            if !self.first {
                self.extra = true;
                return;
            }
            self.values.push(vec![0.0; data.len()]);
        }
        let acc = &mut self.values[self.index];
        if acc.len() == data.len() {
            for (a, x) in acc.iter_mut().zip(&data) {
                *a += f64::from(*x);
            }
        } else {
            self.mismatch = true;
        }
        self.index += 1;
    }
}

/// Puts the means back, parameter by parameter in the same order.
struct Replace {
    means: Vec<Vec<f32>>,
    index: usize,
}

impl ModuleMapper for Replace {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let mean = std::mem::take(&mut self.means[self.index]);
        self.index += 1;
        param.map(|t| {
            let shape = t.shape();
            Tensor::from_data(TensorData::new(mean, shape), &t.device())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anomaly::backend::{NnBackend, choose_device};
    use crate::anomaly::delta_net::{DeltaNet, DeltaNetConfig};

    fn flat(model: &DeltaNet) -> Vec<f32> {
        #[derive(Default)]
        struct All(Vec<f32>);
        impl ModuleVisitor for All {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0.extend(values(param));
            }
        }
        let mut all = All::default();
        model.visit(&mut all);
        all.0
    }

    fn small() -> DeltaNetConfig {
        DeltaNetConfig::new(vec![16, 32, 512], vec![1, 1, 0], vec![1, 1], vec![2, 4, 8])
            .with_patch_size(16)
    }

    #[test]
    fn the_average_is_the_parameter_wise_mean() {
        let md = choose_device(None, NnBackend::Flex).unwrap();
        let (a, b, c) = (
            small().init_seeded(1, &md.device),
            small().init_seeded(2, &md.device),
            small().init_seeded(3, &md.device),
        );
        let (fa, fb, fc) = (flat(&a), flat(&b), flat(&c));
        assert_ne!(fa, fb, "two seeds give two models");
        let mean = flat(&average(&[a.clone(), b, c]).unwrap());
        assert_eq!(mean.len(), fa.len());
        for i in 0..fa.len() {
            let want = ((f64::from(fa[i]) + f64::from(fb[i]) + f64::from(fc[i])) / 3.0) as f32;
            assert_eq!(mean[i], want, "parameter value {i}");
        }
        assert_eq!(flat(&average(std::slice::from_ref(&a)).unwrap()), fa);
        assert_eq!(flat(&average(&[a.clone(), a.clone()]).unwrap()), fa);
    }

    #[test]
    fn models_of_different_shapes_and_none_are_refused() {
        let md = choose_device(None, NnBackend::Flex).unwrap();
        let a = small().init_seeded(1, &md.device);
        let wider =
            DeltaNetConfig::new(vec![16, 64, 512], vec![1, 1, 0], vec![1, 1], vec![2, 4, 8])
                .with_patch_size(16)
                .init_seeded(1, &md.device);
        let e = average(&[a.clone(), wider]).unwrap_err().to_string();
        assert!(e.contains("different"), "{e}");
        // One more encoder block: more parameters than the first model, in
        // either order.
        let deeper =
            DeltaNetConfig::new(vec![16, 32, 512], vec![1, 2, 0], vec![1, 1], vec![2, 4, 8])
                .with_patch_size(16)
                .init_seeded(1, &md.device);
        for pair in [[a.clone(), deeper.clone()], [deeper, a]] {
            let e = average(&pair).unwrap_err().to_string();
            assert!(e.contains("different"), "{e}");
        }
        assert!(
            average::<DeltaNet>(&[])
                .unwrap_err()
                .to_string()
                .contains("no models")
        );
    }

    /// A module of loose parameters, to give two models the same leading
    /// parameters and one more at the end.
    #[derive(Module, Debug)]
    struct Bag {
        params: Vec<Param<Tensor<1>>>,
    }

    #[test]
    fn a_model_with_extra_trailing_parameters_is_refused_in_either_order() {
        let md = choose_device(None, NnBackend::Flex).unwrap();
        let bag = |n: usize| Bag {
            params: (0..n)
                .map(|_| Param::from_tensor(Tensor::<1>::ones([3], &md.device)))
                .collect(),
        };
        assert_eq!(average(&[bag(2), bag(2)]).unwrap().params.len(), 2);
        for pair in [[bag(1), bag(2)], [bag(2), bag(1)]] {
            let e = average(&pair).unwrap_err().to_string();
            assert!(e.contains("different parameter lists"), "{e}");
        }
    }
}
