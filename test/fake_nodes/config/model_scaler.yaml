model_scaler:
  ros__parameters:
    fail_at_start: false
    wait_for_subscribers: ''
