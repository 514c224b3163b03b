! Charge a few collisions through the Fortran binding of the roughcharge C evaluator.
!   fortran_example TABLE.rctable
! Prints one line per collision: u (m/s), r (m), q (C), dq (C), area (m^2), q after (C);
! then the error message of an invalid batch and of a missing file.
! Used by tests/test_c_evaluator.py.
program fortran_example
  use, intrinsic :: iso_c_binding, only: c_ptr, c_double, c_size_t, c_int, c_associated
  use roughcharge_table
  implicit none
  integer, parameter :: n = 5
  real(c_double) :: u(n), r(n), q(n), dq(n), area(n), q_after(n)
  type(c_ptr) :: t, missing
  character(len=512) :: path, msg
  integer(c_int) :: status
  integer :: k

  call get_command_argument(1, path)
  t = rc_open(path, msg)
  if (.not. c_associated(t)) then
    print '(a)', "open failed: " // trim(msg)
    stop 2
  end if
  u = [0.1_c_double, 0.37_c_double, 1.0_c_double, 4.2_c_double, 30.0_c_double]
  r = [1e-4_c_double, 2.5e-4_c_double, 5e-4_c_double, 9.9e-4_c_double, 2e-3_c_double]
  q = [0.0_c_double, -1e-12_c_double, -3e-12_c_double, 1e-12_c_double, -2e-11_c_double]
  status = rc_table_charge(t, int(n, c_size_t), u, r, q, dq, area, q_after)
  if (status /= 0) then
    print '(a)', "error: " // rc_error_message(t)
    stop 3
  end if
  do k = 1, n
    print '(6(1x, es24.16e3))', u(k), r(k), q(k), dq(k), area(k), q_after(k)
  end do
  u(2) = -1.0_c_double
  status = rc_table_charge(t, int(n, c_size_t), u, r, q, dq, area, q_after)
  print '(a)', "error: " // rc_error_message(t)
  call rc_table_close(t)
  missing = rc_open(trim(path) // ".missing", msg)
  if (.not. c_associated(missing)) print '(a)', "open failed: " // trim(msg)
end program fortran_example
