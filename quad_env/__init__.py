"""QuadFIBS: the paper's quadrotor plant, IBS controller, scenarios and Gymnasium envs."""
