! Charge a few particle-particle collisions through the Fortran binding of the roughcharge
! C evaluator (rc_table_charge_pp).
!   fortran_example_pp TABLE.rctable      (a particle-particle table)
! Prints one line per collision: u (m/s), r_a, r_b (m), q_a, q_b (C), dq_a, dq_b (C),
! area (m^2), q_a after, q_b after (C); then the error message of an invalid batch.
! Used by tests/test_c_evaluator.py.
program fortran_example_pp
  use, intrinsic :: iso_c_binding, only: c_ptr, c_double, c_size_t, c_int, c_associated
  use roughcharge_table
  implicit none
  integer, parameter :: n = 4
  real(c_double) :: u(n), ra(n), rb(n), qa(n), qb(n), dqa(n), dqb(n), area(n), qa2(n), qb2(n)
  type(c_ptr) :: t
  character(len=512) :: path, msg
  integer(c_int) :: status
  integer :: k

  call get_command_argument(1, path)
  t = rc_open(path, msg)
  if (.not. c_associated(t)) then
    print '(a)', "open failed: " // trim(msg)
    stop 2
  end if
  u = [0.1_c_double, 0.8_c_double, 2.0_c_double, 9.0_c_double]
  ra = [1e-4_c_double, 3e-4_c_double, 6e-4_c_double, 2e-3_c_double]
  rb = [2e-4_c_double, 3e-4_c_double, 1e-4_c_double, 5e-4_c_double]
  qa = [0.0_c_double, -1e-12_c_double, 2e-12_c_double, 0.0_c_double]
  qb = [0.0_c_double, 1e-12_c_double, -1e-13_c_double, -4e-12_c_double]
  status = rc_table_charge_pp(t, int(n, c_size_t), u, ra, rb, qa, qb, dqa, dqb, area, qa2, qb2)
  if (status /= 0) then
    print '(a)', "error: " // rc_error_message(t)
    stop 3
  end if
  do k = 1, n
    print '(10(1x, es24.16e3))', u(k), ra(k), rb(k), qa(k), qb(k), dqa(k), dqb(k), area(k), &
      qa2(k), qb2(k)
  end do
  rb(3) = 0.0_c_double
  status = rc_table_charge_pp(t, int(n, c_size_t), u, ra, rb, qa, qb, dqa, dqb, area, qa2, qb2)
  print '(a)', "error: " // rc_error_message(t)
  call rc_table_close(t)
end program fortran_example_pp
