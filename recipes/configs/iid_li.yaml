# Launch: python recipes/iid_li.py --config recipes/configs/iid_li.yaml
# Multi-GPU: torchrun --nproc_per_node=8 recipes/iid_li.py --config recipes/configs/iid_li.yaml
# Train IID-LI (intrinsic image decomposition with LiDAR intensity). The paper's settings (crop 256, batch 1, 1,000,000 iterations).
# Override any key on the command line: key=value (dotted, e.g. loss.ic=0 model.dim=32).

iters: 1000000                # training iterations, each one discriminator + one generator step (paper: 1,000,000)
max_train_minutes: null       # stop early (saving, logging, evaluating) after this much training time; null: no limit
seed: 0                       # seeds init, data order, crops/flips and style noise: same seed, same run
device: auto                  # auto (CUDA if available) | cpu | cuda | cuda:N; under torchrun: cuda:LOCAL_RANK
precision: fp32               # fp32 | bf16 (torch.autocast of the forward passes; weights stay fp32)
channels_last: false          # channels-last memory format for weights and activations
deterministic: false          # torch.use_deterministic_algorithms (bit-exact GPU reruns; slower)
threads: 0                    # CPU threads for torch (0: torch's default)
compile: false                # torch.compile the networks for training (liet/train/compile.py; eager fallback with a notice)
out_dir: runs                 # runs are written to <out_dir>/<recipe>-<timestamp>/
run_dir: null                 # write the run exactly here instead (null: a new folder under out_dir)
resume: null                  # null: new run | auto: newest run in out_dir (or run_dir) | a run dir or resume.pt
log_every: 10                 # iterations between log.jsonl records of every loss term and the LRs
image_every: 5000             # iterations between PNG grids in images/ (input, albedo, shade, LiDAR, recon.); 0: never
eval_every: 50000             # iterations between test-split evaluations (logged as eval/*); 0: never
save_every: 5000              # iterations between checkpoints (model.safetensors + resume.pt); the last always saves
tensorboard: false            # also write TensorBoard events to tensorboard/ (pip install 'liet[tensorboard]')
progress: true                # tqdm progress bar with the current losses (rank 0)
check_sync: false             # at the end, check that every process holds identical parameters (debug)
model:                        # the networks: a part per slot and the parts' keys (liet.models.ModelConfig)
  dim: 64                     # width of the first encoder convolution; content code: dim * 2**n_downsample channels
  style_dim: 32               # length of a style code
  n_downsample: 2             # stride-2 convolutions of the content encoder (crops: multiples of 2**n_downsample)
  content_encoder: munit_content # part names (liet ls, docs/parts.md): content encoders E^c_X
  style_encoder: munit_style  # style encoders E^p_X
  generator: adain_decoder    # generators G_X (AdaIN decoder + its style MLP)
  discriminator: multiscale   # discriminators D_X
  mapping: mlp_mapping        # style mappings f_I
  merger: mlp_merger          # USI3D's inverse mapping R, S -> I
  densifier: unet             # IID-LI's LiDAR densification U-Net
  input_range: signed         # signed: networks see x * 2 - 1 (unit: converted USI3D checkpoints)
  n_res: 4                    # residual blocks of the content encoder and the decoder
  activ: relu                 # activation of the encoders, decoders, mappings
  pad_type: reflect           # padding of the encoders and decoders: reflect | zero | replicate
  style_n_downsample: 4       # stride-2 convolutions of the style encoder
  mlp_dim: 256                # hidden width of the AdaIN MLP and the style mappings
  n_layer: 5                  # linear layers of the style mappings and the merger
  dis_dim: 64                 # width of the discriminators' first convolution
  dis_n_layer: 4              # stride-2 conv blocks per discriminator scale
  dis_num_scales: 3           # discriminator scales (crops >= 2**(dis_n_layer + dis_num_scales - 1))
  dis_norm: none              # discriminator normalisation
  dis_activ: lrelu            # discriminator activation
  dis_pad_type: reflect       # discriminator padding
  densifier_width: 32         # channels of the densification U-Net's first level
data:                         # training data
  root: null                  # paired image + LiDAR dataset (docs/data.md layout); null: the embedded synthetic set
  lidar: intensity            # LiDAR of the embedded set: intensity (raw) | reflectivity | ideal (gray albedo: a control); docs/data.md
  domains: null               # unpaired samples: a folder with albedo/ and shade/, or FSVG's; null: <root>/domains
  train_split: train          # training names: <root>/splits/<train_split>.txt (absent: every image)
  test_split: test            # evaluation names: <root>/splits/<test_split>.txt
  crop: 256                   # side of the random square crops (a multiple of 2**model.n_downsample; >= 64 for 3-scale discriminators)
  flip: true                  # random horizontal flips
  batch_size: 1               # samples per iteration and process (paper: 1)
  num_workers: 0              # DataLoader worker processes per training process
optim:                        # Adam for both sides (generator, discriminator); StepLR
  lr: 0.0001                  # learning rate of both Adam optimisers
  beta1: 0.5                  # Adam beta1
  beta2: 0.999                # Adam beta2
  weight_decay: 0.0001        # Adam's L2 weight decay (torch.optim.Adam, not AdamW)
  lr_step: 100000             # StepLR: multiply the learning rates by lr_gamma every lr_step iterations
  lr_gamma: 0.5               # StepLR factor
  fused: true                 # torch's fused Adam kernel (same update up to rounding, ~4x faster optimiser step on CPU)
loss:                         # term weights by term name (0 removes a term) and switches
  adv: 0.1                    # adversarial, D_R on x_RS, x_RI, x_RI~ and D_S on x_SR, x_SI, x_SI~ (gan_w)
  img: 10.0                   # within-domain reconstruction of I, R, S (recon_x_w)
  sty: 0.1                    # style reconstruction, incl. merger(f_I(p_I)) vs p_I (recon_s_w)
  cnt: 0.1                    # content reconstruction (recon_c_w)
  cyc: 10.0                   # cycles I->R->I, I->S->I (mapped and random styles), R->S->R, S->R->S (recon_x_cyc_w)
  phy: 1.0                    # physical |x_I - x_RI * x_SI|, mapped and random styles
  kld: 0.1                    # KL of softmaxed styles: f_I's codes vs the domain samples' codes
  smooth: 1.0                 # multi-scale albedo smoothness guided by the image (0: off)
  gan_mode: lsgan             # lsgan (the reference's) | nsgan (log-likelihood form, LIET eq. 4)
  kld_mode: l1_log            # l1_log (LIET eq. 6 as written) | kl (true KL divergence)
  prior_mean: 10.0            # random styles: albedo ~ N(+prior_mean, I), shade ~ N(-prior_mean, I)
  ic: 1.0                     # intensity consistency: gray(x_RI) vs LiDAR intensity on observed points
  dense: 1.0                  # densification: masked L1 on held-out observed points
  ic_normalize: false         # instance-normalise both maps per image before ic
  lidar_gamma: 1.0            # ic compares gray(x_RI ** lidar_gamma): 2.2 decodes the gamma-encoded albedo to the linear light a LiDAR measures (1: as it is)
  holdout: 0.2                # share of the observed LiDAR points hidden from the densifier for dense
  dense_detach: false          # true: the main networks see the densified map detached: only dense trains the densifier
