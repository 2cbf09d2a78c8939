// "k / n files, ETA" on stderr for the folder modes of apply and eval, only
// when stderr is a terminal: piped or redirected output stays as it was.
#pragma once

#include <chrono>
#include <string>

namespace retarget {

class Progress {
 public:
  // `what`: e.g. "apply"; `total`: the number of items. Silent unless stderr
  // is a terminal and there is more than one item.
  Progress(std::string what, int total);
  ~Progress();  // ends the line it drew
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Call before starting item `item` (its name); counts the ones done so far.
  void Start(const std::string& item);
  // Erases the line drawn (before printing anything else to the terminal).
  void Clear();
  bool shown() const { return shown_; }

 private:
  std::string what_;
  int total_ = 0;
  int done_ = 0;
  bool shown_ = false;
  bool drew_ = false;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace retarget
