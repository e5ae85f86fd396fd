# Launch: python recipes/liet.py --config recipes/configs/liet_quick.yaml
# Demo (make demo): python recipes/liet.py --config recipes/configs/liet_quick.yaml --demo
# CPU-sized preset of liet.yaml: small networks, 128 x 128 crops, bf16 where native (else fp32) on one thread, 500 iterations (at most 7
# minutes) on the embedded synthetic dataset; every other key as in the paper's preset except three LiDAR-path
# settings chosen from measurements (loss.anchor=100, loss.aa_masked_statistics=true, and L_AA's schedule
# loss.aa_start=250 loss.aa_ramp=250; docs/lidar_path.md): eq. 9 as written inverts the LiDAR-path albedo
# (white paint black). The paper's objective exactly: loss.anchor=0 loss.aa_masked_statistics=false
# loss.aa_start=0 loss.aa_ramp=0 (recipes/configs/liet.yaml keeps it).
# The VGG term is off (loss.vgg=0): no pretrained VGG-19 can be downloaded here; give
# loss.vgg=1 loss.vgg_pretrained=true loss.vgg_weights=<file> to turn it on.

iters: 500                    # training iterations, each one discriminator + one generator step (paper: 1,000,000)
max_train_minutes: 7.0        # stop early (saving, logging, evaluating) after this much training time; null: no limit
seed: 0                       # seeds init, data order, crops/flips and style noise: same seed, same run
device: auto                  # auto (CUDA if available) | cpu | cuda | cuda:N; under torchrun: cuda:LOCAL_RANK
precision: auto               # auto: bf16 where the CPU (AVX-512/AMX) or GPU computes it natively, else fp32 (AVX2-only CPUs emulate bf16, ~10x slower) | fp32 | bf16 (autocast; weights stay fp32); bf16 tracks fp32 (benchmarks/RESULTS.md)
channels_last: true           # channels-last memory format for weights and activations
deterministic: false          # torch.use_deterministic_algorithms (bit-exact GPU reruns; slower)
threads: 1                    # CPU threads for torch (0: torch's default); one thread: two such runs side by side fill the 2 cores (liet.threads: benchmarks/RESULTS.md)
compile: false                # torch.compile the networks (liet/train/compile.py); off: here a cold compile takes ~15 min and the compiled step is slower (benchmarks/RESULTS.md)
out_dir: runs                 # runs are written to <out_dir>/<recipe>-<timestamp>/
run_dir: null                 # write the run exactly here instead (null: a new folder under out_dir)
resume: null                  # null: new run | auto: newest run in out_dir (or run_dir) | a run dir or resume.pt
log_every: 10                 # iterations between log.jsonl records of every loss term and the LRs
image_every: 100              # iterations between PNG grids in images/ (input, albedo, shade, LiDAR, recon.); 0: never
eval_every: 0                 # iterations between test-split evaluations (logged as eval/*); 0: never
save_every: 100               # iterations between checkpoints (model.safetensors + resume.pt); the last always saves
tensorboard: false            # also write TensorBoard events to tensorboard/ (pip install 'liet[tensorboard]')
progress: true                # tqdm progress bar with the current losses (rank 0)
check_sync: false             # at the end, check that every process holds identical parameters (debug)
model:                        # the networks: a part per slot and the parts' keys (liet.models.ModelConfig)
  dim: 16                     # width of the first encoder convolution; content code: dim * 2**n_downsample channels (paper: 64)
  style_dim: 8                # length of a style code (paper: 32)
  n_downsample: 2             # stride-2 convolutions of the content encoder (crops: multiples of 2**n_downsample)
  content_encoder: munit_content # part names (liet ls, docs/parts.md): content encoders E^c_X
  style_encoder: munit_style  # style encoders E^p_X
  generator: adain_decoder    # generators G_X (AdaIN decoder + its style MLP)
  discriminator: multiscale   # discriminators D_X
  mapping: mlp_mapping        # style mappings f_I, f_L
  merger: mlp_merger          # USI3D's inverse mapping (usi3d, iid_li; liet has none)
  densifier: unet             # IID-LI's LiDAR densification U-Net (liet has none)
  input_range: signed         # signed: networks see x * 2 - 1 (unit: converted USI3D checkpoints)
  n_res: 4                    # residual blocks of the content encoder and the decoder
  activ: relu                 # activation of the encoders, decoders, mappings
  pad_type: reflect           # padding of the encoders and decoders: reflect | zero | replicate
  style_n_downsample: 4       # stride-2 convolutions of the style encoder
  mlp_dim: 64                 # hidden width of the AdaIN MLP and the style mappings (paper: 256)
  n_layer: 3                  # linear layers of the style mappings (paper: 5)
  dis_dim: 16                 # width of the discriminators' first convolution (paper: 64)
  dis_n_layer: 4              # stride-2 conv blocks per discriminator scale
  dis_num_scales: 3           # discriminator scales (crops >= 2**(dis_n_layer + dis_num_scales - 1))
  dis_norm: none              # discriminator normalisation
  dis_activ: lrelu            # discriminator activation
  dis_pad_type: reflect       # discriminator padding
  densifier_width: 32         # channels of the densification U-Net's first level (unused by liet)
data:                         # training data
  root: null                  # paired image + LiDAR dataset (docs/data.md layout); null: the embedded synthetic set
  lidar: intensity            # LiDAR of the embedded set: intensity (raw) | reflectivity | ideal (gray albedo: a control); docs/data.md
  domains: null               # unpaired samples: a folder with albedo/ and shade/, or FSVG's; null: <root>/domains
  train_split: train          # training names: <root>/splits/<train_split>.txt (absent: every image)
  test_split: test            # evaluation names: <root>/splits/<test_split>.txt
  crop: 128                   # side of the random square crops (a multiple of 2**model.n_downsample; >= 64 for 3-scale discriminators)
  flip: true                  # random horizontal flips
  batch_size: 1               # samples per iteration and process (paper: 1)
  num_workers: 1              # DataLoader worker processes per training process; 1 prepares the next batch while the step runs (same batches; benchmarks/RESULTS.md)
optim:                        # Adam for both sides (generator, discriminator); StepLR
  lr: 0.0001                  # learning rate of both Adam optimisers
  beta1: 0.5                  # Adam beta1
  beta2: 0.999                # Adam beta2
  weight_decay: 0.0001        # Adam's L2 weight decay (torch.optim.Adam, not AdamW)
  lr_step: 100000             # StepLR: multiply the learning rates by lr_gamma every lr_step iterations
  lr_gamma: 0.5               # StepLR factor
  fused: true                 # torch's fused Adam kernel (same update up to rounding, ~4x faster optimiser step on CPU)
loss:                         # term weights by term name (0 removes a term) and switches
  adv: 1.0                    # lambda_adv, eq. 4: D_R(x_RI, x_RL), D_S(x_SI, x_SL), D_L(x_LI), D_I(x_IL)
  img: 100.0                  # lambda_img, eq. 1: within-domain reconstruction of I, L, R, S
  sty: 10.0                   # lambda_sty, eq. 2: style reconstruction of the six translations
  cnt: 1.0                    # lambda_cnt, eq. 3: content reconstruction of the six translations
  kld: 1.0                    # lambda_KLD, eq. 6: softmaxed p_RI, p_SI vs the domain samples' p_R, p_S
  vgg: 0.0                    # lambda_VGG, eq. 5: VGG-19 features of x_RI vs x_I
  phy: 10.0                   # lambda_phy, eq. 7: |x_I - x_RI * x_SI|
  aa: 100.0                   # lambda_AA, eq. 8: albedo alignment of x_RI to stop-grad x_RL (0: Table 4 w/o L_AA)
  smooth: 0.0                 # albedo smoothness (Table 3 '**' variant: 1; the paper's LIET: 0)
  anchor: 100.0               # LiDAR-path anchor: gray(x_RL) vs the intensity on the points (0: the paper, eqs. 1-9; 100 keeps x_RL's polarity, docs/lidar_path.md)
  ilc: true                   # image-LiDAR conversion paths x_LI, x_IL and their terms (false: Table 4 w/o ILC)
  instance_norm: true         # instance normalisation in L_AA (false: Table 4 w/o IN)
  grayscale: true             # gray scale in L_AA (false: Table 4 w/o gray scale)
  aa_masked_statistics: true  # L_AA statistics over LiDAR pixels only (false: over the masked map, eq. 8 as written; true: measured better, docs/lidar_path.md)
  aa_mode: eq8                # L_AA's form: eq8 (the paper) | ratio | flat (log-ratios of nearby points only)
  aa_radius: 3                # ratio / flat: largest pixel offset of a point pair
  aa_sigma: 0.1               # flat: log-contrast below which x_RL counts as flat
  aa_start: 250               # iterations before L_AA is switched on (0: from the start, the paper; 250 keeps a seed's LiDAR-path GAN failure out of x_RI, docs/lidar_path.md)
  aa_ramp: 250                # iterations of a linear ramp of L_AA's weight after aa_start (0: none, the paper)
  anchor_normalize: true      # the anchor compares instance-normalised maps (over the LiDAR points)
  lidar_gamma: 1.0            # albedo ** lidar_gamma (linear light) where compared with the LiDAR / in L_AA (1: as stored, the paper)
  mask_lidar: true            # L-domain terms only on observed LiDAR pixels (docs/data.md); false: eq. 1 literally
  gan_mode: lsgan             # lsgan (the reference's) | nsgan (eq. 4's log-likelihood form)
  kld_mode: l1_log            # l1_log (eq. 6 as written) | kl (true KL divergence)
  vgg_pretrained: false       # ImageNet VGG-19 weights from vgg_weights (false: random VGG, tests only)
  vgg_weights: null           # VGG-19 weights file (torchvision vgg19-dcbb9e9d.pth or timm safetensors); null: $LIET_VGG19_WEIGHTS
