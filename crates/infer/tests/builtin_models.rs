//! The models shipped in `models/` are there, load, are what their cards say (the Cornell
//! one a GD-only RG-D network, the VMRD one a multi-task network over the VMRD class list),
//! stay within the 25 MB a shipped model may take, and come with their card and curves.

use mtgrasp_infer::BuiltinModel;
use mtgrasp_model::{Device, InputMode, MultiTaskNet};

#[test]
fn every_built_in_model_loads_and_is_what_its_card_says() {
    for model in BuiltinModel::ALL {
        let file = model.weights().unwrap();
        let bytes = std::fs::metadata(&file).unwrap().len();
        assert!(bytes <= 25_000_000, "{model}: {bytes} bytes");
        let net = MultiTaskNet::load(&file, &Device::flex()).unwrap();
        let cfg = net.config();
        match model {
            BuiltinModel::Cornell => {
                assert!(
                    !cfg.od.enabled && cfg.classes.is_empty(),
                    "{model}: GD only"
                );
                assert_eq!(cfg.input.mode, InputMode::Rgd);
            }
            BuiltinModel::VmrdSim => {
                assert!(cfg.od.enabled, "{model}: objects and relations");
                // the VMRD class list (the data set's), trained on piles of 8 of them
                assert_eq!(cfg.classes, mtgrasp_data::VMRD_CLASSES);
                assert_eq!(cfg.input.mode, InputMode::Rgb);
            }
        }
        let dir = file.parent().unwrap();
        for f in ["README.md", "curves.png", "train.toml"] {
            assert!(dir.join(f).is_file(), "{model}: {f} missing");
        }
    }
}
