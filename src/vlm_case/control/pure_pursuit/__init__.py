"""The reference controller: pure-pursuit steering and a PI speed loop (``controller``), with
its settings (``config``); VLM-MPC steers with the same tracker."""
