// Times NknNetwork::Step (one frame for B streams) at the paper size, CPU,
// one thread, no autograd: the serving cost per frame.
//   nn_step_bench [hidden_size=512] [layers=2] [device=cpu]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "model/nn/device.h"
#include "model/nn/nkn_network.h"

int main(int argc, char** argv) {
  retarget::NetworkConfig config;
  if (argc > 1) config.hidden_size = std::atoi(argv[1]);
  if (argc > 2) config.layers = std::atoi(argv[2]);
  const auto device = retarget::ParseDevice(argc > 3 ? argv[3] : "cpu");
  if (!device.ok() || !config.Validate().ok()) {
    std::fprintf(
        stderr, "%s\n",
        std::string(device.ok() ? config.Validate().message() : device.status().message()).c_str());
    return 2;
  }
  torch::set_num_threads(1);
  torch::manual_seed(0);
  torch::NoGradGuard no_grad;
  retarget::NknNetwork net(config, retarget::Normalization());
  net.eval();
  net.to(*device);
  std::printf("NknNetwork::Step, hidden %d x %d layers, %s, 1 thread\n", config.hidden_size,
              config.layers, device->str().c_str());
  for (int64_t batch : {1, 16, 64}) {
    const torch::Tensor x = torch::randn({batch, retarget::kFrameFeatureSize}).to(*device);
    const torch::Tensor s = torch::randn({batch, retarget::kPoseFeatureSize}).to(*device);
    retarget::RecurrentState state = net.InitialState(batch);
    for (int i = 0; i < 20; ++i) state = net.Step(x, s, state).state;  // warm-up
    std::vector<double> ms;
    for (int i = 0; i < 200; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      retarget::StepResult r = net.Step(x, s, state);
      if (device->is_cuda()) r.positions.cpu();  // wait for the device
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      state = r.state;
    }
    std::sort(ms.begin(), ms.end());
    double mean = 0;
    for (double v : ms) mean += v / ms.size();
    std::printf("batch %3ld: mean %.3f ms, median %.3f ms, p90 %.3f ms (%.3f ms per stream)\n",
                static_cast<long>(batch), mean, ms[ms.size() / 2], ms[ms.size() * 9 / 10],
                ms[ms.size() / 2] / batch);
  }
  return 0;
}
